"""sags_brax: SAGS (Skills As Gradients in latent Space) in JAX on Brax/MJX.

Quick start::

    import sags_brax
    agent = sags_brax.train(sags_brax.Config(skills=8), out="runs/a8")
    obs, arrived = agent.reach([0.5, -0.3])
"""

from sags_brax import envs
from sags_brax.agent import Agent, load
from sags_brax.config import Config
from sags_brax.envs import make
from sags_brax.evaluation import evaluate
from sags_brax.runner import train

__all__ = ["Agent", "Config", "envs", "evaluate", "load", "make", "train"]
__version__ = "0.1.0"
