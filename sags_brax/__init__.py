"""sags_brax: SAGS (Skills As Gradients in latent Space) in JAX on Brax/MJX.

Quick start::

    import sags_brax
    agent = sags_brax.train(sags_brax.Config(skills=8), out="runs/a8")
    records, arrived = agent.reach([0.5, -0.3])    # records["pos"]: the path
    ant = sags_brax.train(sags_brax.Config.for_env("ant"), out="runs/ant")
    names, agents = sags_brax.sweep(sags_brax.Config(), "runs/s", seeds=8)  # one program
    d = sags_brax.train(sags_brax.Config(method="diayn"))  # or "metra": same harness
    result = sags_brax.compare("amoeba", "runs/compare")   # runs/compare/COMPARE.md
"""

import contextlib as _contextlib
import io as _io
import os as _os
import sys as _sys

if _os.path.basename(_sys.argv[0] if _sys.argv else "") == "sags-brax":
    # the command line's stderr is for progress and errors: XLA's C++ log would add three
    # lines per program loaded from the compilation cache (sags_brax.programs)
    _os.environ.setdefault("TF_CPP_MIN_LOG_LEVEL", "3")

# mujoco.mjx prints "Failed to import warp" to stdout when its optional GPU backend is not
# installed; that would corrupt the JSON our CLI prints. Import it once, quietly.
with _contextlib.redirect_stdout(_io.StringIO()):
    import mujoco.mjx.warp  # noqa: F401

from sags_brax import envs  # noqa: E402
from sags_brax.agent import Agent, load  # noqa: E402
from sags_brax.compare import compare  # noqa: E402
from sags_brax.config import Config  # noqa: E402
from sags_brax.envs import make  # noqa: E402
from sags_brax.evaluation import evaluate  # noqa: E402
from sags_brax.report import report  # noqa: E402
from sags_brax.runner import train  # noqa: E402
from sags_brax.sweep import sweep  # noqa: E402

__all__ = ["Agent", "Config", "compare", "envs", "evaluate", "load", "make", "report", "sweep",
           "train"]
__version__ = "0.1.0"
