"""The loop's hand-over to the logger: never blocks, a bounded backlog, every dropped batch counted."""

import pickle
import socket
import threading
import time

import pytest

from omr_rt.logs.logger import BACKLOG_BATCHES, HandOver

RECORD = bytes(1000)  # a batch of one record: each batch pickles to the same size


@pytest.fixture
def pair():
    loop_end, peer = socket.socketpair(socket.AF_UNIX, socket.SOCK_SEQPACKET)
    loop_end.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, 4096)  # the kernel's minimum: a few batches
    yield loop_end, peer
    loop_end.close()
    peer.close()


def hand_over(sock, **kw):
    handover = HandOver(sock, **kw)
    assert sock.getblocking() is False  # the loop never waits on the socket
    return handover


def flush_batch(handover, index):
    handover.add((index, RECORD))
    handover.flush()


def fill_socket(handover):
    """Flush numbered batches until one stays in the backlog (the socket is full); returns how many."""
    index = 0
    while not handover.backlog:
        flush_batch(handover, index)
        index += 1
        assert index < 10_000, "the socket never filled"
    return index


def received(peer):
    peer.setblocking(False)
    out = []
    while True:
        try:
            out.append(pickle.loads(peer.recv(1 << 20)))
        except BlockingIOError:
            return out


def test_batches_reach_the_peer_whole_and_in_order(pair):
    loop_end, peer = pair
    handover = hand_over(loop_end, capacity=3)
    handover.add(("a", 1))
    handover.add(("b", 2))
    handover.flush()
    handover.flush()  # nothing pending: nothing sent
    flush_batch(handover, 7)
    assert received(peer) == [[("a", 1), ("b", 2)], [(7, RECORD)]]
    assert (handover.batches, handover.dropped_batches, handover.failed) == (2, 0, False)


def test_a_peer_that_does_not_read_fills_the_backlog_to_capacity_then_the_oldest_are_dropped(pair):
    loop_end, peer = pair
    handover = hand_over(loop_end, capacity=3)
    sent = fill_socket(handover)  # batches 0 .. sent-2 went out, batch sent-1 waits
    in_socket = handover.batches
    assert in_socket == sent - 1 and len(handover.backlog) == 1
    for extra in range(2):  # the backlog grows to its capacity ...
        flush_batch(handover, sent + extra)
    assert len(handover.backlog) == 3 and handover.dropped_batches == 0
    for extra in range(2, 7):  # ... and then each new batch drops the oldest waiting one
        flush_batch(handover, sent + extra)
        assert len(handover.backlog) == 3 and handover.dropped_batches == extra - 1
    total = sent + 7
    assert handover.batches == in_socket and handover.dropped_batches == 5
    assert handover.batches + len(handover.backlog) + handover.dropped_batches == total
    # the peer reads at last: what was in the socket, then the newest 3; the 5 in between are gone
    got = [batch[0][0] for batch in received(peer)]
    assert got == list(range(in_socket))
    handover.flush()
    got += [batch[0][0] for batch in received(peer)]
    assert got == list(range(in_socket)) + [total - 3, total - 2, total - 1]
    assert not handover.backlog and handover.batches == in_socket + 3 and handover.dropped_batches == 5
    assert handover.failed is False


def test_a_peer_that_closes_fails_the_hand_over_and_counts_the_backlog_as_dropped(pair):
    loop_end, peer = pair
    handover = hand_over(loop_end, capacity=4)
    sent = fill_socket(handover)
    for extra in range(2):
        flush_batch(handover, sent + extra)
    assert len(handover.backlog) == 3 and handover.dropped_batches == 0
    peer.close()
    flush_batch(handover, sent + 2)  # 4 waiting: all four are lost with the peer
    assert handover.failed is True
    assert handover.dropped_batches == 4 and not handover.backlog
    batches = handover.batches
    flush_batch(handover, sent + 3)  # later batches are dropped one by one, still without blocking
    assert handover.dropped_batches == 5 and handover.batches == batches and not handover.backlog


def test_a_peer_gone_before_anything_waits(pair):
    loop_end, peer = pair
    handover = hand_over(loop_end)
    peer.close()
    handover.flush()  # nothing pending: nothing to lose
    assert handover.failed is False and handover.dropped_batches == 0
    flush_batch(handover, 0)
    assert handover.failed is True and handover.dropped_batches == 1 and handover.batches == 0


def test_drain_sends_the_backlog_once_the_peer_reads(pair):
    loop_end, peer = pair
    handover = hand_over(loop_end, capacity=100)
    sent = fill_socket(handover)
    for extra in range(5):
        flush_batch(handover, sent + extra)
    waiting = len(handover.backlog)
    assert waiting == 6
    started = time.monotonic()
    handover.drain(0.02)  # nobody reads: gives up after the timeout (retrying every 5 ms), keeps the backlog
    elapsed = time.monotonic() - started
    assert 0.02 <= elapsed < 0.02 + 0.5  # the timeout, and at most one retry's sleep more
    assert len(handover.backlog) == waiting
    got = []

    def read():  # the logger catching up, while the loop drains at its stop
        peer.settimeout(10.0)
        while len(got) < sent + 5:
            got.append(pickle.loads(peer.recv(1 << 20)))

    reader = threading.Thread(target=read)
    reader.start()
    handover.drain(10.0)
    reader.join(10.0)
    assert [batch[0][0] for batch in got] == list(range(sent + 5))
    assert not handover.backlog and handover.dropped_batches == 0 and handover.batches == sent + 5


def test_drain_with_nothing_waiting_returns_at_once(pair):
    loop_end, peer = pair
    handover = hand_over(loop_end)
    flush_batch(handover, 0)
    started = time.monotonic()
    handover.drain(5.0)
    assert time.monotonic() - started < 2.5  # not the 5 s of the timeout
    assert [batch[0][0] for batch in received(peer)] == [0]


def test_the_default_backlog_is_ten_seconds_at_one_kilohertz(pair):
    assert HandOver(pair[0]).capacity == BACKLOG_BATCHES == 10_000


def fill_blocking(handover):
    """fill_socket for a blocking hand-over: filled without blocking, then blocking again."""
    handover.blocking = False
    sent = fill_socket(handover)
    handover.blocking = True
    return sent


def slow_reader(peer, count, delay_s, got):
    """The logger behind: a batch every delay_s."""
    def read():
        peer.settimeout(10.0)
        while len(got) < count:
            got.append(pickle.loads(peer.recv(1 << 20))[0][0])
            time.sleep(delay_s)
    thread = threading.Thread(target=read)
    thread.start()
    return thread


def test_blocking_waits_for_a_slow_peer_and_drops_nothing(pair):
    loop_end, peer = pair
    handover = hand_over(loop_end, capacity=2, blocking=True)
    sent = fill_blocking(handover)  # a full socket: the next flush waits
    got = []
    reader = slow_reader(peer, sent + 40, 0.002, got)
    for k in range(40):
        flush_batch(handover, sent + k)
        assert not handover.backlog  # each flush returns once its batch is in the socket
    reader.join(10.0)
    assert got == list(range(sent + 40))
    assert handover.dropped_batches == 0 and handover.batches == sent + 40 and handover.waits >= 1


def test_not_blocking_the_same_slow_peer_loses_batches(pair):
    loop_end, peer = pair
    handover = hand_over(loop_end, capacity=2)
    sent = fill_socket(handover)
    for k in range(40):
        flush_batch(handover, sent + k)
    assert handover.dropped_batches == 40 - 2 + 1 and handover.waits == 0


def test_blocking_gives_up_on_a_peer_that_takes_nothing(pair):
    loop_end, peer = pair
    handover = hand_over(loop_end, capacity=2, blocking=True, block_timeout_s=0.05)
    sent = fill_blocking(handover)
    started = time.monotonic()
    flush_batch(handover, sent)
    assert 0.05 <= time.monotonic() - started < 2.0  # waited, once, then back to the backlog's rules
    assert len(handover.backlog) == 2 and handover.dropped_batches == 0 and not handover.failed


def test_blocking_on_a_closed_peer_fails_at_once(pair):
    loop_end, peer = pair
    handover = hand_over(loop_end, blocking=True, block_timeout_s=30.0)
    fill_blocking(handover)
    peer.close()
    started = time.monotonic()
    flush_batch(handover, 10_000)
    assert handover.failed is True and time.monotonic() - started < 2.0 and not handover.backlog
