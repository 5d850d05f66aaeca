"""Shared fixtures: the repository's golden experiment, a LocalCluster."""

from __future__ import annotations

from pathlib import Path

import pytest

#: The repository root (python/tests/ is two levels below it).
REPO = Path(__file__).resolve().parents[2]
GOLDEN = REPO / "tests" / "golden"
#: The experiment format's examples, with digests.txt (what `hw-bridge run` gives).
EXAMPLES = REPO / "examples"


def example_digests() -> dict:
    """examples/digests.txt: file name -> the digest `hw-bridge run FILE --json` gives."""
    out = {}
    for line in (EXAMPLES / "digests.txt").read_text().splitlines():
        line = line.strip()
        if line and not line.startswith("#"):
            name, digest = line.split()
            out[name] = digest
    return out


def golden_digest() -> str:
    """The digest of tests/golden/digest.txt (its one line that is not a comment)."""
    lines = [l.strip() for l in (GOLDEN / "digest.txt").read_text().splitlines()]
    (digest,) = [l for l in lines if l and not l.startswith("#")]
    return digest


@pytest.fixture(scope="session")
def cluster_client():
    """A Dask client on a LocalCluster of two single-threaded worker processes."""
    # Imported, not skipped when missing: the test extras install it.
    import distributed

    cluster = distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    )
    client = distributed.Client(cluster)
    try:
        yield client
    finally:
        client.close()
        cluster.close()
