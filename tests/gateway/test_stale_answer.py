"""A late answer must not be taken for the answer to a later packet.

Protocol 2.0 statuses carry no sequence number and every WRITE is answered by the same empty
status. When a WRITE's answer comes after the host has given up on it (a loaded machine, a
slow device) and the host's next WRITE is lost, a host that takes the first status it sees
counts the lost WRITE as done: in an upload, a chunk never reaches the slot and the CRC-32
check fails at the end (the ``test_upload_at_1_percent_completes`` failure under load)."""

from __future__ import annotations

import struct
from collections.abc import Callable

from app.gateway import control_table as ct
from app.gateway import protocol as p
from app.gateway.client import GatewayClient, NoAnswerError
from app.gateway.virtual import VirtualGateway
from tests.gateway.relay import LateAnswerRelay


def _writes_to(address: int) -> Callable[[p.Packet], bool]:
    def match(pkt: p.Packet) -> bool:
        return pkt.instruction == p.WRITE and struct.unpack_from("<H", pkt.params)[0] == address

    return match


def test_late_write_answer_is_not_taken_for_the_next_writes() -> None:
    expected_crc = 0x1234ABCD
    with VirtualGateway() as gw, LateAnswerRelay(
        gw.port, hold=_writes_to(ct.ADDR_SLOT_LENGTH), drop=_writes_to(ct.ADDR_SLOT_CRC_EXPECTED)
    ) as relay:
        with GatewayClient(relay.port, timeout=0.05, retries=3) as client:
            try:  # the device applies it, but its answer comes only after the host gave up
                params = p.write_params(ct.ADDR_SLOT_LENGTH, struct.pack("<I", 100))
                client.transact(p.WRITE, params, expect_len=0, retries=0)
            except NoAnswerError:
                pass
            else:
                raise AssertionError("the held answer arrived in time")
            client.write_u32(ct.ADDR_SLOT_CRC_EXPECTED, expected_crc)  # its first copy is lost
        regs = gw.device.regs
        assert len(relay.dropped) == 1 and relay.held is None  # the scenario did happen
        assert struct.unpack_from("<I", regs, ct.ADDR_SLOT_LENGTH)[0] == 100
        assert struct.unpack_from("<I", regs, ct.ADDR_SLOT_CRC_EXPECTED)[0] == expected_crc
