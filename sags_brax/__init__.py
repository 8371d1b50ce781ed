"""sags_brax: SAGS (Skills As Gradients in latent Space) in JAX on Brax/MJX.

Quick start::

    import sags_brax
    agent = sags_brax.train(sags_brax.Config(skills=8), out="runs/a8")
    records, arrived = agent.reach([0.5, -0.3])    # records["pos"]: the path
    ant = sags_brax.train(sags_brax.Config.for_env("ant"), out="runs/ant")
"""

import contextlib as _contextlib
import io as _io

# mujoco.mjx prints "Failed to import warp" to stdout when its optional GPU backend is not
# installed; that would corrupt the JSON our CLI prints. Import it once, quietly.
with _contextlib.redirect_stdout(_io.StringIO()):
    import mujoco.mjx.warp  # noqa: F401

from sags_brax import envs  # noqa: E402
from sags_brax.agent import Agent, load  # noqa: E402
from sags_brax.config import Config  # noqa: E402
from sags_brax.envs import make  # noqa: E402
from sags_brax.evaluation import evaluate  # noqa: E402
from sags_brax.runner import train  # noqa: E402

__all__ = ["Agent", "Config", "envs", "evaluate", "load", "make", "train"]
__version__ = "0.1.0"
