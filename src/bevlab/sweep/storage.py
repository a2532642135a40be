"""Optuna storages from one string: SQLite by default, a journal file, or any RDB URL.

- ``None``: ``sqlite:///<study dir>/optuna.db`` (one machine, several processes);
- ``journal:<path>``: ``JournalStorage(JournalFileBackend(path))`` (many processes on a
  shared file system, e.g. a cluster's home directory);
- ``postgresql://user@host:port/db``, ``mysql+pymysql://...``, ``sqlite:///...``:
  ``RDBStorage`` (many machines).
"""

from __future__ import annotations

from pathlib import Path

import optuna
from optuna.storages import JournalStorage, RDBStorage
from optuna.storages.journal import JournalFileBackend


def open_storage(url: str | None, study_dir: Path) -> optuna.storages.BaseStorage:
    if url is None:
        study_dir.mkdir(parents=True, exist_ok=True)
        url = f"sqlite:///{study_dir / 'optuna.db'}"
    try:
        if url.startswith("journal:"):
            path = Path(url[len("journal:") :])
            path.parent.mkdir(parents=True, exist_ok=True)
            return JournalStorage(JournalFileBackend(str(path)))
        if url.startswith("sqlite:"):
            # several local workers: wait for the file lock instead of failing at once
            return RDBStorage(url, engine_kwargs={"connect_args": {"timeout": 60}})
        if "://" not in url:
            raise ValueError("expected journal:<path> or a database URL such as postgresql://...")
        return RDBStorage(url, engine_kwargs={"pool_pre_ping": True})
    except Exception as e:
        raise RuntimeError(f"storage={url}: cannot open the Optuna storage: {e}") from e
