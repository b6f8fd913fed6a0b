"""One bus contract over three buses: localcan, python-can's virtual bus and SocketCAN on vcan0.

After python-can's ``test/back2back_test.py``: members of one bus send to each other and
every field must arrive. :class:`BusContract` is the contract; a subclass says how to open a
member and states what its interface documents differently (python-can's virtual bus hands
FD payloads over as sent, where SocketCAN and localcan pad them to a length a DLC can say;
SocketCAN marks every frame sent on this host as not received). :class:`CrossesProcesses`
adds a member in another process, for the buses that join processes. The socketcan class
runs where /sys/class/net/vcan0 exists: on a robot computer, or in ``make test-vcan``'s VM.
"""

import json
import subprocess
import sys
import time
from pathlib import Path

import can
import pytest
from can.util import dlc2len, len2dlc

from bus_member import fields

MEMBER = str(Path(__file__).with_name("bus_member.py"))
TIMEOUT = 5.0  # [s] for a frame that was sent; never reached unless the frame is lost
VCAN = Path("/sys/class/net/vcan0")


class BusContract:
    """The contract; ``bus1`` and ``bus2`` are two members of a fresh bus."""

    INTERFACE = ""
    PADS_FD_DATA = True  # an FD payload arrives padded with zeros to the next length a DLC can say
    OTHERS_ARE_RX = True  # frames sent by other members arrive with is_rx True

    def bus_channel(self, unique: str) -> str:
        return unique

    def options(self) -> dict:
        return {}

    def skip_unless_fd(self) -> None:
        """Skip where the bus cannot carry CAN FD frames here."""

    def open(self, **kwargs) -> can.BusABC:
        return can.Bus(interface=self.INTERFACE, channel=self.channel, **self.options(), **kwargs)

    @pytest.fixture(autouse=True)
    def members(self, channel):
        self.channel = self.bus_channel(channel)
        self.bus1 = self.open()
        try:
            self.bus2 = self.open()
        except BaseException:
            self.bus1.shutdown()
            raise
        yield
        self.bus1.shutdown()
        self.bus2.shutdown()

    def expected(self, sent: can.Message) -> tuple:
        """The fields of ``sent`` as a member receives it."""
        data = b"" if sent.is_remote_frame else bytes(sent.data)
        if sent.is_fd and self.PADS_FD_DATA:
            data = data.ljust(dlc2len(len2dlc(len(data))), b"\0")
        dlc = len(data) if sent.is_fd and self.PADS_FD_DATA else sent.dlc
        return (sent.arbitration_id, sent.is_extended_id, sent.is_remote_frame, sent.is_error_frame, sent.is_fd,
                sent.bitrate_switch, sent.error_state_indicator, dlc, data)

    def assert_carried(self, got, sent: can.Message) -> None:
        assert got is not None, f"{self.INTERFACE}: {sent} was not received"
        assert (got.arbitration_id, got.is_extended_id, got.is_remote_frame, got.is_error_frame, got.is_fd,
                got.bitrate_switch, got.error_state_indicator, got.dlc, bytes(got.data)) == self.expected(sent)

    def send_and_receive(self, msg: can.Message) -> None:
        """bus1 -> bus2, then bus2 -> bus1: every field arrives, and nothing else."""
        for sender, receiver in ((self.bus1, self.bus2), (self.bus2, self.bus1)):
            sender.send(msg)
            self.assert_carried(receiver.recv(TIMEOUT), msg)
        assert self.bus1.recv(0) is None and self.bus2.recv(0) is None

    # -- the contract ------------------------------------------------------------

    def test_nothing_arrives_when_nothing_was_sent(self):
        assert self.bus1.recv(0.1) is None and self.bus2.recv(0) is None

    def test_a_second_shutdown_is_harmless(self):
        self.bus1.shutdown()
        self.bus1.shutdown()

    def test_fileno_is_a_descriptor_or_not_implemented(self):
        try:
            fileno = self.bus1.fileno()
        except NotImplementedError:
            return
        assert fileno == -1 or fileno > 0

    def test_classical_frames_carry_0_to_8_bytes(self):
        for length in range(9):
            self.send_and_receive(can.Message(arbitration_id=0x100 + length, is_extended_id=False,
                                              data=bytes(range(0xA0, 0xA0 + length))))

    def test_standard_and_extended_ids_at_both_ends_of_their_range(self):
        for ident, extended in ((0, False), (0x7FF, False), (0, True), (0x1FFFFFFF, True)):
            self.send_and_receive(can.Message(arbitration_id=ident, is_extended_id=extended, data=b"\x5a"))

    def test_remote_frames_keep_their_dlc_and_carry_no_data(self):
        for dlc in (0, 1, 8):
            self.send_and_receive(can.Message(arbitration_id=0x200 + dlc, is_extended_id=False,
                                              is_remote_frame=True, dlc=dlc))

    def test_timestamps_are_absolute_increasing_and_finer_than_a_second(self):
        stamps = []
        for k in range(3):
            before = time.time()
            self.bus2.send(can.Message(arbitration_id=0x300 + k, is_extended_id=False, data=b""))
            got = self.bus1.recv(TIMEOUT)
            after = time.time()
            assert got is not None and before - 1e-3 <= got.timestamp <= after + 1e-3  # the epoch's clock
            stamps.append(got.timestamp)
            time.sleep(0.01)
        assert stamps == sorted(stamps) and len(set(stamps)) == 3
        assert sum(s % 1 for s in stamps) > 0  # python-can #1021: not whole seconds

    def test_own_frames_come_back_only_when_asked_and_not_as_received(self):
        with self.open(receive_own_messages=True) as bus3:
            bus3.send(can.Message(arbitration_id=0x310, is_extended_id=False, data=b"\x01"))
            own, other = bus3.recv(TIMEOUT), self.bus1.recv(TIMEOUT)
            assert own is not None and other is not None and (own.arbitration_id, other.arbitration_id) == (0x310,) * 2
            assert own.is_rx is False and other.is_rx is self.OTHERS_ARE_RX
            self.bus1.send(can.Message(arbitration_id=0x311, is_extended_id=False, data=b"\x02"))
            assert bus3.recv(TIMEOUT).arbitration_id == 0x311 and self.bus2.recv(TIMEOUT).arbitration_id == 0x310
            assert self.bus1.recv(0.1) is None  # bus1 does not hear itself
            assert self.bus2.recv(TIMEOUT).arbitration_id == 0x311 and bus3.recv(0) is None

    def test_every_member_gets_its_own_message_instance(self):
        with self.open(receive_own_messages=True) as bus3:
            bus3.send(can.Message(arbitration_id=0x300, is_extended_id=False, data=[2, 1, 3]))
            got1, got2, got3 = self.bus1.recv(TIMEOUT), self.bus2.recv(TIMEOUT), bus3.recv(TIMEOUT)
            assert bytes(got1.data) == bytes(got2.data) == bytes(got3.data) == b"\x02\x01\x03"
            got1.data[0] = 4
            assert bytes(got2.data) == bytes(got3.data) == b"\x02\x01\x03"

    def test_fd_frames_carry_64_bytes_without_bitrate_switch(self):
        self.skip_unless_fd()
        self.send_and_receive(can.Message(arbitration_id=0x56789, is_extended_id=True, is_fd=True,
                                          data=bytes(range(64))))

    def test_fd_frames_carry_48_bytes_with_bitrate_switch(self):
        self.skip_unless_fd()
        self.send_and_receive(can.Message(arbitration_id=0x98765, is_extended_id=True, is_fd=True,
                                          bitrate_switch=True, data=[0xFF] * 48))

    def test_fd_frames_keep_the_error_state_indicator(self):
        self.skip_unless_fd()
        self.send_and_receive(can.Message(arbitration_id=0x123, is_extended_id=False, is_fd=True,
                                          bitrate_switch=True, error_state_indicator=True, data=b"\x33" * 20))

    def test_fd_frames_of_every_length_from_0_to_64(self):
        self.skip_unless_fd()
        for length in range(65):
            self.send_and_receive(can.Message(arbitration_id=0x400 + length, is_extended_id=False, is_fd=True,
                                              data=bytes(range(1, 1 + length))))

    def test_filters_pass_what_python_cans_rule_passes(self):
        filters = [{"can_id": 0x123, "can_mask": 0x7FF, "extended": False},
                   {"can_id": 0x1000, "can_mask": 0x1F000, "extended": True}]
        sent = [can.Message(arbitration_id=0x123, is_extended_id=False, data=b"\x01"),
                can.Message(arbitration_id=0x124, is_extended_id=False, data=b"\x02"),
                can.Message(arbitration_id=0x123, is_extended_id=True, data=b"\x03"),
                can.Message(arbitration_id=0x1ABC, is_extended_id=True, data=b"\x04"),
                can.Message(arbitration_id=0x2ABC, is_extended_id=True, data=b"\x05")]
        if self.fd_here():
            sent.append(can.Message(arbitration_id=0x123, is_extended_id=False, is_fd=True, data=b"\x06"))
        self.bus2.set_filters(filters)
        with self.open(can_filters=filters) as bus3:
            for msg in sent:
                self.bus1.send(msg)
            for receiver in (self.bus2, bus3):
                got = [receiver.recv(TIMEOUT) for _ in range(len(sent) - 3)]
                assert [bytes(m.data)[0] for m in got] == [1, 4, 6][:len(sent) - 3]
                assert receiver.recv(0.1) is None

    def test_a_burst_arrives_whole_and_in_order(self):
        count = 100
        for k in range(count):
            self.bus1.send(can.Message(arbitration_id=0x500, is_extended_id=False, data=k.to_bytes(2, "little")))
        got = [self.bus2.recv(TIMEOUT) for _ in range(count)]
        assert [int.from_bytes(m.data, "little") for m in got] == list(range(count))
        assert self.bus2.recv(0.1) is None

    def test_send_periodic_sends_for_its_duration_then_stops(self):
        period, duration = 0.02, 0.5
        self.bus2.send_periodic(can.Message(arbitration_id=0x600, is_extended_id=False, data=b"\x01"),
                                period, duration)
        got = []
        while len(got) < 100 and (msg := self.bus1.recv(1.0)) is not None:
            got.append(msg)
        assert 5 <= len(got) <= duration / period + 1, len(got)
        assert got[-1].timestamp - got[0].timestamp <= duration + 0.25

    def test_a_periodic_task_takes_new_data_and_stops_when_told(self):
        task = self.bus2.send_periodic(can.Message(arbitration_id=0x601, is_extended_id=False, data=b"\x01"), 0.02)
        assert bytes(self.bus1.recv(TIMEOUT).data) == b"\x01"
        task.modify_data(can.Message(arbitration_id=0x601, is_extended_id=False, data=b"\x02"))
        seen = []
        while len(seen) < 100 and (msg := self.bus1.recv(TIMEOUT)) is not None and bytes(msg.data) != b"\x02":
            seen.append(msg)
        assert msg is not None and bytes(msg.data) == b"\x02" and set(bytes(m.data) for m in seen) <= {b"\x01"}
        task.stop()
        stragglers = 0
        while self.bus1.recv(0.3) is not None:
            stragglers += 1
            assert stragglers <= 2
        assert self.bus1.recv(0.3) is None

    def fd_here(self) -> bool:
        try:
            self.skip_unless_fd()
        except pytest.skip.Exception:
            return False
        return True


class CrossesProcesses:
    """For buses that join processes: a member in another process sees what this one sends."""

    def test_every_kind_of_frame_crosses_a_process_boundary_both_ways(self):
        frames = [can.Message(arbitration_id=0x10, is_extended_id=False, data=b""),
                  can.Message(arbitration_id=0x7FF, is_extended_id=False, data=bytes(range(8))),
                  can.Message(arbitration_id=0x1FFFFFFF, is_extended_id=True, data=b"\x01\x02\x03"),
                  can.Message(arbitration_id=0x11, is_extended_id=False, is_remote_frame=True, dlc=3)]
        if self.fd_here():
            frames += [can.Message(arbitration_id=0x12, is_extended_id=False, is_fd=True, data=bytes(range(64))),
                       can.Message(arbitration_id=0x13, is_extended_id=True, is_fd=True, bitrate_switch=True,
                                   data=b"\x07" * 10),
                       can.Message(arbitration_id=0x14, is_extended_id=False, is_fd=True, bitrate_switch=True,
                                   error_state_indicator=True, data=b"\x08" * 20)]
        proc = subprocess.Popen([sys.executable, MEMBER, self.INTERFACE, self.channel, json.dumps(self.options()),
                                 str(len(frames))], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        try:
            assert proc.stdout.readline().strip() == "joined", proc.stderr.read()
            sent_at = []
            for msg in frames:
                before = time.time()
                self.bus1.send(msg)
                sent_at.append((before, time.time()))
                self.assert_carried(self.bus1.recv(60.0), msg)  # its echo, from the other process
            out, err = proc.communicate(timeout=120)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.communicate()
        assert proc.returncode == 0, err
        seen = json.loads(out.strip().splitlines()[-1])
        assert [tuple(s[:-1]) for s in seen] == [tuple(fields(self.to_message(msg))) for msg in frames]
        assert all(before - 1e-3 <= s[-1] <= after + 1e-3 for s, (before, after) in zip(seen, sent_at))

    def to_message(self, sent: can.Message) -> can.Message:
        """``sent`` as a member receives it."""
        ident, extended, remote, error, fd, brs, esi, dlc, data = self.expected(sent)
        return can.Message(arbitration_id=ident, is_extended_id=extended, is_remote_frame=remote,
                           is_error_frame=error, is_fd=fd, bitrate_switch=brs, error_state_indicator=esi, dlc=dlc,
                           data=data)


class TestLocalcan(BusContract, CrossesProcesses):
    INTERFACE = "localcan"


class TestVirtual(BusContract):
    INTERFACE = "virtual"
    PADS_FD_DATA = False  # python-can's virtual bus hands a copy of the message over


class TestSocketcan(BusContract, CrossesProcesses):
    INTERFACE = "socketcan"
    OTHERS_ARE_RX = False  # SocketCAN: a frame sent from this host arrives with MSG_DONTROUTE

    def bus_channel(self, unique: str) -> str:
        if not VCAN.exists():
            pytest.skip("no vcan0 on this host (/sys/class/net/vcan0 does not exist); "
                        "`make test-vcan` runs these tests in a VM that has one")
        return "vcan0"

    def options(self) -> dict:
        return {"fd": True}

    def skip_unless_fd(self) -> None:
        mtu = int((VCAN / "mtu").read_text())
        if mtu < 72:
            pytest.skip(f"vcan0 carries classical frames only (MTU {mtu}): `ip link set vcan0 mtu 72` for CAN FD")
