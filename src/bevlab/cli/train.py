"""Train a BEV network: ``bevlab-train [+experiment=...] [overrides]`` (or
``python src/train.py ...``, ``python -m bevlab.cli.train ...``).

Writes ``config.yaml``, ``metrics.json`` and ``checkpoints/`` into the run store's
directory of the resolved config's run key (``bevlab.runs``: ``outputs/runs/<key>``), the
one that the report and the sweeps use too: rerunning the same command resumes from
``checkpoints/last.ckpt``, or reuses the finished run. Ends with the job's budget ladder
(``bevlab.report.ladder``): the same job at other budgets and seeds in the run store and
``reports/runs/``, converged or climbing, and its time to accuracy.
"""

import sys
from pathlib import Path

import hydra
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig

from bevlab.cli import refuse_bad_yaml, user_errors_in_one_line
from bevlab.config import register_resolvers
from bevlab.console import quiet_console

register_resolvers()


@hydra.main(version_base="1.3", config_path="../conf", config_name="train")
@user_errors_in_one_line("train")
def run(cfg: DictConfig) -> None:
    from lightning.pytorch.utilities import rank_zero_only

    from bevlab.jobs import train
    from bevlab.report.ladder import job_lines

    quiet_console()  # after Hydra's logging set-up
    train(cfg, Path(HydraConfig.get().runtime.output_dir))
    if rank_zero_only.rank == 0:  # the job's budget ladder, once (as its IoU summary)
        overrides = " ".join(HydraConfig.get().overrides.task)
        print(f"\nBudget ladder of this job (python -m bevlab.report.ladder {overrides}):")
        print("\n".join(job_lines(cfg)))


def main() -> None:
    """bevlab-train: a selected config file that is not YAML is refused in one line, then
    Hydra's main (``run``) composes the config from the command line."""
    refuse_bad_yaml("train", sys.argv[1:])
    run()


if __name__ == "__main__":
    main()
