#!/usr/bin/env python3
"""Capture labelled training features (see --help): pr2_perception.cli.feature_capture."""
import sys

from pr2_perception.cli.feature_capture import main

if __name__ == "__main__":  # guarded: --jobs worker processes (spawn) import this file again
    sys.exit(main())
