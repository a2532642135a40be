"""``python src/train.py ...``: the ``bevlab-train`` console script from a checkout (see
``bevlab.cli.train``)."""

from bevlab.cli.train import main

if __name__ == "__main__":
    main()
