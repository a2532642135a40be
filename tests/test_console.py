"""The console of an entry point: each named filter drops its line and nothing else,
Lightning's lines are printed once, and a warning about the user's config stays."""

import logging
import re
import warnings

import pytest

from bevlab.console import LOG_FILTERS, WARNING_FILTERS, quiet_console
from tests.helpers import run_script, smoke_cache


@pytest.mark.parametrize("name", sorted(LOG_FILTERS))
def test_each_log_filter_drops_its_line_and_no_other(name, caplog):
    logger_name, text = LOG_FILTERS[name]
    quiet_console()
    with caplog.at_level(logging.INFO):
        logging.getLogger(logger_name).warning("before %s after", text)
        logging.getLogger(logger_name).warning("a line about the run")
    assert [r.getMessage() for r in caplog.records] == ["a line about the run"]


@pytest.mark.parametrize("name", sorted(WARNING_FILTERS))
def test_each_warning_filter_drops_its_warning_and_no_other(name):
    example = {"lightning_leafspec": "`isinstance(treespec, LeafSpec)` is deprecated, use x"}
    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("always")
        quiet_console()
        warnings.warn(example[name], UserWarning, stacklevel=1)
        warnings.warn("trainer.x: a value of your config", UserWarning, stacklevel=1)
    assert [str(w.message) for w in seen] == ["trainer.x: a value of your config"]


@pytest.mark.slow
def test_a_training_in_a_log_file_shows_each_line_once_and_no_noise(tmp_path):
    """stdout and stderr not a terminal (``make train > train.log``)."""
    done = run_script(
        "train.py", "profile=smoke", "trainer.progress_bar=true",
        f"paths.output_dir={tmp_path}", f"paths.cache_dir={smoke_cache()}",
    )  # fmt: skip
    out = done.stdout + done.stderr
    assert done.returncode == 0, out[-3000:]
    for text in ("litlogger", "LeafSpec", "limit_val_batches=1.0", "No CUDA runtime"):
        assert text not in out, text
    assert out.count("`Trainer.fit` stopped: `max_steps=4` reached.") == 1, out[-3000:]
    # progress as log lines, not a bar that prints once at the end (issue 37)
    assert "step 4/4  loss " in out and " s/step  ETA 0m00s" in out, out[-3000:]
    assert "Epoch 0/" not in out and "v_num" not in out
    assert re.search(r"evaluation: batch (\d+)/\1  [0-9.]+ s/batch  ETA 0m00s", out), out[-3000:]
    # Lightning's warning about a value the user sets (trainer.log_every_n_steps) stays
    assert "smaller than the logging interval" in out
