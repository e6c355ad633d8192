"""Applications with a known answer (issue 26): finite MDPs from operations research, energy,
finance, medicine, traffic and queueing, each with its field's discount (``env.gamma``), its classical policies
(``env.baselines()``) and an exact optimum (``ql.solve``). One page each in
``docs/applications/``."""

from qlearn.envs.applications.american_put import AmericanPut
from qlearn.envs.applications.base import ApplicationEnv, baseline_values
from qlearn.envs.applications.battery import Battery
from qlearn.envs.applications.execution import OptimalExecution
from qlearn.envs.applications.intersection import Intersection
from qlearn.envs.applications.inventory import Inventory
from qlearn.envs.applications.load_balancing import LoadBalancing
from qlearn.envs.applications.recommendation import Recommendation
from qlearn.envs.applications.sepsis import ICUSepsis

APPLICATIONS = {
    "inventory": (Inventory, "Periodic-review inventory (Scarf 1960): Poisson demand, lost sales or backorders; "
                             "base-stock and (s,S) baselines."),
    "load-balancing": (LoadBalancing, "Routing jobs to two finite-buffer servers (Winston 1977), uniformized; "
                                      "join-shortest-queue, random and round-robin baselines."),
    "intersection": (Intersection, "A two-phase signalised intersection: Bernoulli arrivals, min green, lost time; "
                                   "Webster fixed-time, max-pressure and longest-queue-first baselines."),
    "battery": (Battery, "Battery energy arbitrage against a daily price profile; idle and median-threshold "
                         "baselines."),
    "american-put": (AmericanPut, "American put on a Cox-Ross-Rubinstein tree (optimal stopping): V* is the "
                                  "option's price; European and exercise-when-in-money baselines."),
    "recommendation": (Recommendation, "Slates for a user whose satisfaction follows what they click (RecSim's long-term "
                                       "satisfaction, finite); myopic and random baselines; SlateQ's env."),
    "icu-sepsis": (ICUSepsis, "ICU-Sepsis (Choudhary, Gupta & Thomas 2024): 716 states, 25 fluid x vasopressor doses, "
                              "reward 1 for survival; random and clinicians' baselines (needs qlearn[apps])."),
    "optimal-execution": (OptimalExecution, "Selling a block against impact and risk (Almgren & Chriss 2001), "
                                            "whole shares; TWAP and Almgren-Chriss baselines."),
}

NEEDS = {"icu-sepsis": "icu_sepsis"}  # the module of the extra an env's data comes from


def register_applications() -> None:
    from qlearn.envs.registry import register

    for name, (factory, description) in APPLICATIONS.items():
        register(name, factory, description, needs=NEEDS.get(name))


__all__ = ["APPLICATIONS", "AmericanPut", "ApplicationEnv", "Battery", "ICUSepsis", "Intersection", "Inventory", "LoadBalancing",
           "OptimalExecution", "Recommendation", "baseline_values", "register_applications"]
