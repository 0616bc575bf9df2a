"""Progress bars for the command line: the ``progress(stage, done, total)`` callbacks of
:mod:`sensors` (``read_dump``, ``Dump.align``, ``ingest_dump``) drawn with ``rich``.

The library stays free of any UI: it calls a plain function; this module turns the calls
into one bar per stage, with elapsed time and ETA, on stderr.
"""

from __future__ import annotations

from contextlib import contextmanager
from typing import Any, Callable, Iterator, Mapping, Optional

ProgressCallback = Callable[[str, float, float], None]

#: bar labels of the stages reported by sensors/
STAGE_LABELS = {"read": "reading cards", "align": "clock alignment", "write": "writing Parquet"}


@contextmanager
def progress_bars(enabled: bool = True,
                  labels: Optional[Mapping[str, str]] = None) -> Iterator[Optional[ProgressCallback]]:
    """A ``progress(stage, done, total)`` callback that draws one bar per stage (None when disabled).

    Parameters
    ----------
    enabled : False (``--quiet``) yields None: no bar, nothing printed.
    labels : stage -> bar label (default :data:`STAGE_LABELS`; unknown stages are shown by name).
    """
    if not enabled:
        yield None
        return
    from rich.console import Console
    from rich.progress import (
        BarColumn,
        Progress,
        TaskProgressColumn,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    names = dict(STAGE_LABELS if labels is None else labels)
    bars = Progress(TextColumn("{task.description:<16}"), BarColumn(), TaskProgressColumn(), TimeElapsedColumn(),
                    TextColumn("ETA"), TimeRemainingColumn(), console=Console(stderr=True))
    tasks: dict[str, Any] = {}  # rich's TaskID per stage

    def update(stage: str, done: float, total: float) -> None:
        task = tasks.get(stage)
        if task is None:
            task = tasks[stage] = bars.add_task(names.get(stage, stage), total=max(float(total), 1e-12))
        bars.update(task, completed=float(done), total=max(float(total), 1e-12))

    with bars:
        yield update
