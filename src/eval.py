"""``python src/eval.py ...``: the ``bevlab-eval`` console script from a checkout (see
``bevlab.cli.eval``)."""

from bevlab.cli.eval import main

if __name__ == "__main__":
    main()
