#!/usr/bin/env python3
"""Train the object classifier on a feature_capture training set (see --help): pr2_perception.cli.train_svm."""
import sys

from pr2_perception.cli.train_svm import main

if __name__ == "__main__":  # guarded: --jobs worker processes (spawn) import this file again
    sys.exit(main())
