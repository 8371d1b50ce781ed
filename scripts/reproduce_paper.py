#!/usr/bin/env python
"""Reproduce the SAGS paper's experiments: a thin wrapper of ``sags-brax reproduce``.

    python scripts/reproduce_paper.py                 # n = 2 and 8, 3 seeds -> results/
    python scripts/reproduce_paper.py --seeds 1 --iterations 20 --out /tmp/quick

See ``sags-brax reproduce --help`` for every option.
"""

import sys

from sags_brax.cli import main

if __name__ == "__main__":
    sys.exit(main(["reproduce", *sys.argv[1:]]))
