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
