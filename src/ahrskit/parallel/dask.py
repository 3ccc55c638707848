"""A Dask cluster as an Executor: ``with dask_executor("tcp://host:8786") as ex:``."""

from __future__ import annotations

from concurrent.futures import Executor


class dask_executor:
    """``with dask_executor(address) as ex:`` — the Executor of a Dask scheduler's client.

    The scheduler and workers run elsewhere (``dask scheduler``, ``dask worker ADDRESS``);
    the workers need ahrskit installed. ``timeout_s`` bounds the connection.
    """

    def __init__(self, address: str, timeout_s: float = 30.0) -> None:
        try:
            from distributed import Client
        except ImportError:
            raise ValueError(
                "--dask needs the optional extra ahrskit[dask]: pip install -e '.[dask]'"
            ) from None
        try:
            self._client = Client(address, timeout=timeout_s)
        except OSError as exc:
            raise ValueError(f"no Dask scheduler reachable at {address!r}: {exc}") from None

    def __enter__(self) -> Executor:
        return self._client.get_executor()

    def __exit__(self, *exc: object) -> None:
        self._client.close()


def _free_port(host: str) -> int:
    import socket

    with socket.socket() as s:
        s.bind((host, 0))
        return int(s.getsockname()[1])


class loopback_cluster:
    """``with loopback_cluster(2) as address:`` — ``dask scheduler`` and ``n_workers``
    ``dask worker`` commands started as separate processes on 127.0.0.1 (a free port; one
    thread each), waited for (at most ``timeout_s``), and always stopped on exit.

    Exactly what a user types in three terminals (see docs/parallel.md), for tests and
    benchmarks. ``log_dir`` keeps their output (default: a temporary folder).
    """

    def __init__(self, n_workers: int = 2, *, timeout_s: float = 180.0,
                 log_dir: str | None = None) -> None:
        self.n_workers, self.timeout_s, self.log_dir = n_workers, timeout_s, log_dir
        self.procs: list = []
        self._files: list = []

    def __enter__(self) -> str:
        import shutil
        import sys
        import tempfile
        from pathlib import Path

        from distributed import Client

        cli = shutil.which("dask", path=str(Path(sys.executable).parent)) or shutil.which("dask")
        if cli is None:
            raise ValueError("the `dask` command is missing: pip install -e '.[dask]'")
        logs = Path(self.log_dir or tempfile.mkdtemp(prefix="ahrskit-dask-"))
        port = _free_port("127.0.0.1")
        self.address = f"tcp://127.0.0.1:{port}"
        commands = [[cli, "scheduler", "--host", "127.0.0.1", "--port", str(port),
                     "--no-dashboard"]]
        commands += [[cli, "worker", self.address, "--host", "127.0.0.1", "--nthreads", "1",
                      "--no-nanny", "--no-dashboard", "--name", f"w{k}",
                      "--local-directory", str(logs / f"w{k}")] for k in range(self.n_workers)]
        try:
            for k, cmd in enumerate(commands):
                self._start(cmd, logs / f"{cmd[1]}{k}.log")
            with Client(self.address, timeout=self.timeout_s) as client:
                client.wait_for_workers(self.n_workers, timeout=self.timeout_s)
        except BaseException:
            self.__exit__()
            raise
        return self.address

    def _start(self, cmd: list[str], log) -> None:
        import subprocess

        self._files.append(open(log, "w"))
        self.procs.append(subprocess.Popen(cmd, stdout=self._files[-1],
                                           stderr=subprocess.STDOUT, cwd=log.parent))

    def worker_pids(self) -> list[int]:
        """Process ids of the workers (after the scheduler's)."""
        return [p.pid for p in self.procs[1:]]

    def __exit__(self, *exc: object) -> None:
        import subprocess

        for proc in reversed(self.procs):
            if proc.poll() is None:
                proc.terminate()
        for proc in reversed(self.procs):
            try:
                proc.wait(timeout=20)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(timeout=20)
        for f in self._files:
            f.close()
        self.procs, self._files = [], []
