#!/usr/bin/env python
"""Optuna hyperparameter studies of a Tennis setup: ``python tune.py --help``.

The logic lives in :mod:`sb3_tennis.tuning`; this is the command at the repository root.
"""

from sb3_tennis.tuning import main

if __name__ == "__main__":
    main()
