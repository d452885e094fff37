"""Progress display for steps that take more than a couple of seconds (tqdm)."""

import contextlib
import sys
import time
from collections.abc import Callable, Iterator

from tqdm import tqdm

Progress = Callable[[int, int, str], None]


@contextlib.contextmanager
def progress_bar(description: str, *, total: int | None = None, enabled: bool = True) -> Iterator[Progress]:
    """A progress callback `progress(done, total, message)` drawn as a tqdm bar on stderr.

    Off a terminal (CI logs, pipes) the bar is replaced by one line at the start and one
    at the end, so logs stay readable.
    """
    interactive = enabled and sys.stderr.isatty()
    if enabled and not interactive:
        print(f"{description} ...", file=sys.stderr, flush=True)
    start = time.perf_counter()
    bar = tqdm(total=total, desc=description, disable=not interactive, leave=False, dynamic_ncols=True)

    def update(done: int, total_now: int, message: str) -> None:
        if bar.total != total_now:
            bar.total = total_now
        bar.n = done
        bar.set_postfix_str(message, refresh=False)
        bar.refresh()

    try:
        yield update
    finally:
        bar.close()
        if enabled:
            print(f"{description}: done in {time.perf_counter() - start:.0f} s", file=sys.stderr, flush=True)
