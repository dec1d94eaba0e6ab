"""The tests' own port allocator: disjoint blocks per xdist worker, below the ephemeral range."""

import socket

from tests import ports


def test_worker_blocks_are_disjoint_and_below_the_ephemeral_range(monkeypatch):
    monkeypatch.setenv("PYTEST_XDIST_WORKER_COUNT", "2")
    blocks = []
    for worker in ("gw0", "gw1"):
        monkeypatch.setenv("PYTEST_XDIST_WORKER", worker)
        blocks.append(set(ports._block()))
    assert blocks[0] and blocks[1] and not blocks[0] & blocks[1]
    assert max(blocks[0] | blocks[1]) < max(ports._ephemeral_low(), ports.LOWEST + 2000)


def test_ports_come_in_turn_and_a_taken_one_is_not_free():
    taken = [ports.free_udp_port() for _ in range(3)]
    assert len(set(taken)) == 3 and all(ports._bindable(p) for p in taken)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("127.0.0.1", taken[0]))
        assert not ports._bindable(taken[0])
