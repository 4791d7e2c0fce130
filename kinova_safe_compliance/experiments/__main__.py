"""``python -m kinova_safe_compliance.experiments <experiment> ...`` (see cli.py)."""

from kinova_safe_compliance.experiments.cli import main

if __name__ == "__main__":  # not when a worker process of a run imports it
    raise SystemExit(main())
