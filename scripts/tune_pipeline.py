#!/usr/bin/env python3
"""Tune the pipeline parameters on simulated scenes (see --help): pr2_perception.cli.tune_pipeline."""
import sys

from pr2_perception.cli.tune_pipeline import main

if __name__ == "__main__":  # guarded, like the other scripts: importing this file runs nothing
    sys.exit(main())
