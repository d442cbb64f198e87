"""The same chunked tasks as :mod:`cosim.run.pool`, on a ``dask.distributed`` cluster.

A ``LocalCluster`` of worker processes when no scheduler address is given,
an existing scheduler (``dask scheduler`` / ``dask worker``) otherwise.  Each
Dask task is a chunk of runs; ``shared`` (the base scenario) is scattered
once.  A chunk whose worker dies is split into single runs, and a single run
that still kills its worker is marked ``crashed``; a run that raises is
reported like in the local pool.  Every task is deterministic, so the rows do
not depend on the cluster.  ``dask[distributed]`` is the optional extra
``lbkan-fmu[dask]``.
"""

from __future__ import annotations

import time
import traceback
import weakref

from cosim.errors import ConfigError
from cosim.run.isolate import ChildResult


def _chunk(fn, shared, chunk):
    from lbkan_fmu.errors import ConfigError as Config, LbkanError

    out = []
    for i, args in chunk:
        try:
            out.append((i, "ok", fn(shared, *args, progress=None), "", ""))
        except LbkanError as exc:
            out.append((i, "error", None, str(exc), "config" if isinstance(exc, Config) else "run"))
        except Exception:
            out.append((i, "exception", None, traceback.format_exc(), ""))
    return out


#: The largest first message a Dask scheduler's handshake can plausibly be (it is a few hundred bytes).
HANDSHAKE_MAX = 1 << 20

# The LocalCluster that client_for made for a client, closed with it by close() (a client of a
# --scheduler has none); weak keys: a client dropped without close() takes its entry along.
_OWN_CLUSTERS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def _probe(scheduler: str, timeout: float) -> None:
    """Refuse, within ``timeout`` s, a ``tcp://`` address where no Dask scheduler answers.

    ``distributed`` connects within its timeout but then waits for the
    scheduler's handshake without one (a port that accepts and says nothing
    hangs it for good), and reads a non-Dask banner as the size of a frame
    (``Unable to allocate 2.82 EiB``).  A scheduler sends its handshake as
    soon as it accepts: an 8-byte length, then the message; so the first 8
    bytes, read here with a deadline, tell.  Other schemes (tls, ws, ...)
    are left to ``distributed``.
    """
    import socket
    import struct

    from distributed.comm.addressing import parse_address, parse_host_port

    try:
        scheme, loc = parse_address(scheduler)
        if scheme != "tcp":
            return
        host, port = parse_host_port(loc)
    except (ValueError, TypeError) as exc:
        raise ConfigError(f"--scheduler {scheduler}: expected tcp://HOST:PORT ({exc})") from None
    head = b""
    try:
        with socket.create_connection((host, port), timeout=timeout) as conn:
            conn.settimeout(timeout)
            while len(head) < 8:
                chunk = conn.recv(8 - len(head))
                if not chunk:
                    break
                head += chunk
    except socket.timeout:
        raise ConfigError(f"--scheduler {scheduler}: no Dask handshake within {timeout:g} s (the port "
                          f"{'accepts connections but sends nothing' if not head else 'stopped sending'}; "
                          f"is it a Dask scheduler?)") from None
    except OSError as exc:
        raise ConfigError(f"--scheduler {scheduler}: cannot reach the Dask scheduler ({exc.strerror or exc})") from None
    if len(head) < 8:
        raise ConfigError(f"--scheduler {scheduler}: the port closed the connection without a Dask handshake "
                          f"(is it a Dask scheduler?)")
    (size,) = struct.unpack("Q", head)       # as distributed reads it (native order)
    if not 0 < size <= HANDSHAKE_MAX:
        raise ConfigError(f"--scheduler {scheduler}: does not speak the Dask protocol (it sent {head!r}...; "
                          f"is it a Dask scheduler?)")


def client_for(scheduler: str | None, workers: int, connect_timeout: float = 5.0):
    """A ``distributed.Client``: to ``scheduler``, or to a new LocalCluster of ``workers`` processes."""
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        raise ConfigError("--executor dask needs dask.distributed: pip install 'lbkan-fmu[dask]'") from None
    if scheduler:
        deadline = time.monotonic() + connect_timeout
        _probe(scheduler, connect_timeout)
        try:
            return Client(scheduler, timeout=max(0.5, deadline - time.monotonic()))
        except (OSError, TimeoutError, ValueError, MemoryError) as exc:
            raise ConfigError(f"--scheduler {scheduler}: cannot reach the Dask scheduler "
                              f"({exc.__class__.__name__}: {str(exc).splitlines()[0] if str(exc) else ''})") from None
    cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                           dashboard_address=None)
    client = Client(cluster)
    _OWN_CLUSTERS[client] = cluster            # closed with the client (close)
    return client


def run_dask(fn, shared, arg_list, workers: int, scheduler: str | None = None, chunk_size: int | None = None,
             client=None):
    """Yield ``(i, ChildResult)`` for ``fn(shared, *arg_list[i], progress=None)`` as chunks end."""
    from distributed import as_completed

    own = client is None
    client = client or client_for(scheduler, workers)
    try:
        n_workers = max(1, len(client.scheduler_info().get("workers", {})) or workers)
        size = chunk_size or max(1, min(64, len(arg_list) // (4 * n_workers)))
        items = list(enumerate(arg_list))
        remote = client.scatter(shared, broadcast=True)
        futures = {client.submit(_chunk, fn, remote, items[k:k + size], pure=False): items[k:k + size]
                   for k in range(0, len(items), size)}
        queue = as_completed(list(futures))
        try:
            for fut in queue:
                chunk = futures.pop(fut)
                try:
                    results = fut.result()
                except Exception as exc:                 # the worker died (KilledWorker) or was lost
                    if len(chunk) > 1:
                        for item in chunk:
                            single = client.submit(_chunk, fn, remote, [item], pure=False)
                            futures[single] = [item]
                            queue.add(single)
                        continue
                    results = [(chunk[0][0], "crashed", None, f"{exc.__class__.__name__}: {exc}", "")]
                for i, status, value, text, kind in results:
                    if status == "crashed":
                        yield i, ChildResult("crashed", signal_name=text)
                    else:
                        yield i, ChildResult(status, value, text, kind)
        finally:
            for fut in futures:
                fut.cancel()
    finally:
        if own:
            close(client)


def close(client) -> None:
    """Close ``client`` and the LocalCluster :func:`client_for` made for it, if any."""
    cluster = _OWN_CLUSTERS.pop(client, None)
    client.close()
    if cluster is not None:
        cluster.close()
