"""Bumble side of the BLE end-to-end tests of roverhat-ble.

Two Bumble virtual controllers share one virtual radio link (LocalLink):
- "board": exposed as an H4 server on 127.0.0.1 (the port is printed as the
  first line on stdout); the Rust side under test connects to it and runs
  its BLE host stack (trouble-host) over it.
- "phone": driven by a Bumble host acting as a central.

Usage: python harness.py peripheral [--no-window]
       python harness.py central [--first-report | --reset]
       python harness.py bonded-peer | pair-at-once | pair-after-discovery

Every check prints one JSON line {"check": name, "ok": bool, ...}; the exit
code is 0 only if all checks passed. The Rust test reads the lines and
asserts on them, and checks the firmware core's side (motors, counters).

Bumble's controller lacks a few commands a host stack sends; a shim on the
H4 server answers them (Read RSSI, LE Set Data Length, LE Set PHY). The
listening socket sets TCP_NODELAY, or every HCI round trip waits for
delayed acknowledgements.
"""

import asyncio
import json
import logging
import os
import socket
import struct
import sys

from bumble import hci
from bumble.att import ATT_Error
from bumble.controller import Controller
from bumble.core import AdvertisingData, UUID
from bumble.device import Device, Peer
from bumble.host import Host
from bumble.keys import MemoryKeyStore
from bumble.link import LocalLink
from bumble.pairing import PairingConfig, PairingDelegate

BASE = "-70a4-4ca2-bb15-ee436024a55b"
SERVICE = UUID("c9dd0001" + BASE)
MAILBOX = UUID("c9dd0002" + BASE)
COMMAND = UUID("c9dd0003" + BASE)
RESPONSE = UUID("c9dd0004" + BASE)
UNSOLICITED = UUID("c9dd0005" + BASE)

SUCCESS, INV_PARAM, INV_CMD = 0x0000, 0x00FD, 0x00FE
INSUFFICIENT_AUTHENTICATION = 0x05

FAILED = []


def report(check, ok, **extra):
    print(json.dumps({"check": check, "ok": bool(ok), **extra}), flush=True)
    if not ok:
        FAILED.append(check)


# ---- the H4 server in front of the board's controller ----------------------

SHIM_COMPLETE = {
    0x1405: lambda params: bytes([0]) + params[:2] + bytes([0xC4]),  # Read RSSI: -60 dBm
    0x2022: lambda params: bytes([0]) + params[:2],  # LE Set Data Length
}
SHIM_STATUS = {0x2032}  # LE Set PHY: Command Status only


class H4Server:
    """Feeds H4 packets between one TCP client and a Bumble controller."""

    def __init__(self, controller):
        self.controller = controller
        self.writer = None
        self.connected = asyncio.Event()
        controller.host = self  # the controller sends to on_packet

    def on_packet(self, packet):
        if self.writer is not None:
            self.writer.write(packet)

    def answer(self, event_code, payload):
        self.on_packet(bytes([hci.HCI_EVENT_PACKET, event_code, len(payload)]) + payload)

    async def serve(self, reader, writer):
        sock = writer.get_extra_info("socket")
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self.writer = writer
        self.connected.set()
        try:
            while True:
                kind = (await reader.readexactly(1))[0]
                if kind == hci.HCI_COMMAND_PACKET:
                    head = await reader.readexactly(3)
                    body = await reader.readexactly(head[2])
                    opcode = struct.unpack_from("<H", head)[0]
                    if opcode in SHIM_COMPLETE:
                        ret = SHIM_COMPLETE[opcode](body)
                        self.answer(0x0E, bytes([1]) + struct.pack("<H", opcode) + ret)
                        continue
                    if opcode in SHIM_STATUS:
                        self.answer(0x0F, bytes([0, 1]) + struct.pack("<H", opcode))
                        continue
                    packet = bytes([kind]) + head + body
                elif kind == hci.HCI_ACL_DATA_PACKET:
                    head = await reader.readexactly(4)
                    body = await reader.readexactly(struct.unpack_from("<H", head, 2)[0])
                    packet = bytes([kind]) + head + body
                else:
                    return
                self.controller.on_packet(packet)
        except (asyncio.IncompleteReadError, ConnectionError):
            return


# ---- the phone -------------------------------------------------------------


class Phone:
    def __init__(self, controller, address="F0:F1:F2:F3:F4:F5"):
        self.device = Device(
            name="phone",
            address=hci.Address(address),
            host=Host(controller, controller),
        )
        self.device.pairing_config_factory = lambda _conn: PairingConfig(
            sc=True,
            mitm=False,
            bonding=True,
            # The phone's identity is the random static address it connects
            # from, so the board finds the bond again on reconnecting.
            identity_address_type=PairingConfig.AddressType.RANDOM,
            delegate=PairingDelegate(io_capability=PairingDelegate.NO_OUTPUT_NO_INPUT),
        )
        self.device.keystore = MemoryKeyStore()
        self.responses = asyncio.Queue()
        self.telemetry = []

    async def find_board(self, timeout=10.0):
        """The address advertising the service UUID, and the name it gives
        in its scan response."""
        found = asyncio.get_running_loop().create_future()
        seen = {}

        def on_adv(adv):
            entry = seen.setdefault(str(adv.address), {"uuid": False, "name": None})
            uuids = adv.data.get(
                AdvertisingData.INCOMPLETE_LIST_OF_128_BIT_SERVICE_CLASS_UUIDS
            ) or []
            entry["uuid"] |= SERVICE in uuids
            name = adv.data.get(AdvertisingData.COMPLETE_LOCAL_NAME) or adv.data.get(
                AdvertisingData.SHORTENED_LOCAL_NAME
            )
            if name:
                entry["name"] = name if isinstance(name, str) else bytes(name).decode()
            if entry["uuid"] and entry["name"] and not found.done():
                found.set_result((adv.address, entry["name"]))

        self.device.on("advertisement", on_adv)
        await self.device.start_scanning(filter_duplicates=True)
        try:
            return await asyncio.wait_for(found, timeout)
        finally:
            self.device.remove_listener("advertisement", on_adv)
            await self.device.stop_scanning()

    async def connect(self, address):
        conn = await self.device.connect(address)
        peer = Peer(conn)
        await peer.discover_services()
        await peer.discover_characteristics()
        chars = {}
        for s in peer.services:
            for c in s.characteristics:
                chars[c.uuid] = c
        return conn, peer, chars

    async def command(self, chars, cmd_id, mailbox):
        await chars[MAILBOX].write_value(bytes(mailbox).ljust(20, b"\0"), with_response=True)
        await chars[COMMAND].write_value(struct.pack("<H", cmd_id), with_response=True)
        value = await asyncio.wait_for(self.responses.get(), 2.0)
        return struct.unpack("<HH", value)

    async def listen(self, chars):
        # Subscribed once per link; the CCCD write comes after the handlers.
        await chars[RESPONSE].subscribe(lambda v: self.responses.put_nowait(bytes(v)))
        loop = asyncio.get_running_loop()
        await chars[UNSOLICITED].subscribe(
            lambda v: self.telemetry.append((loop.time(), bytes(v)))
        )


async def refused(coro):
    try:
        await coro
    except ATT_Error as e:
        return e.error_code
    return None


async def peripheral():
    link = LocalLink()
    board = Controller("board", link=link, public_address="00:00:00:00:00:B0")
    phone_ctrl = Controller("phone", link=link, public_address="F0:F1:F2:F3:F4:F5")
    h4 = H4Server(board)
    server = await asyncio.start_server(h4.serve, "127.0.0.1", 0)
    port = server.sockets[0].getsockname()[1]
    print(port, flush=True)
    await asyncio.wait_for(h4.connected.wait(), 30)

    phone = Phone(phone_ctrl)
    await phone.device.power_on()

    address, name = await phone.find_board()
    report("found_by_service_uuid", address is not None, address=str(address))
    report("name", name.startswith("RoverHat"), name=name)
    conn, peer, chars = await phone.connect(address)

    # D25: an unencrypted write is refused and moves nothing.
    code = await refused(
        chars[MAILBOX].write_value(bytes([50]).ljust(20, b"\0"), with_response=True)
    )
    report("unencrypted_mailbox_refused", code == INSUFFICIENT_AUTHENTICATION, code=code)
    code = await refused(chars[COMMAND].write_value(struct.pack("<H", 0x0003), with_response=True))
    report("unencrypted_command_refused", code == INSUFFICIENT_AUTHENTICATION, code=code)

    # Pair: LE Secure Connections, Just Works, bonded (inside the window).
    await phone.listen(chars)
    await conn.pair()
    report("paired_encrypted", conn.is_encrypted, sc=conn.sc)

    # Commands over Mailbox + Command, answered on Command Response.
    rsp = await phone.command(chars, 0x0003, [50])
    report("set_motor1_success", rsp == (0x0003, SUCCESS), rsp=rsp)
    rsp = await phone.command(chars, 0x0003, [101])
    report("throttle_101_inv_param", rsp == (0x0003, INV_PARAM), rsp=rsp)
    rsp = await phone.command(chars, 0x0042, [])
    report("unknown_id_inv_cmd", rsp == (0x0042, INV_CMD), rsp=rsp)
    rsp = await phone.command(chars, 0x0019, [1])
    report("telemetry_on", rsp == (0x0019, SUCCESS), rsp=rsp)

    # Telemetry at 1 Hz as the D15 pair, 100 ms apart, one index.
    await asyncio.sleep(2.5)
    t = phone.telemetry
    pairs = [(a, b) for a, b in zip(t, t[1:]) if a[1][0] == 1 and b[1][0] == 2]
    ok = len(pairs) >= 2 and all(a[1][1] == b[1][1] for a, b in pairs)
    gaps = [round(b[0] - a[0], 3) for a, b in pairs]
    ok = ok and all(0.05 <= g <= 0.2 for g in gaps)
    report("telemetry_pairs", ok, packets=len(t), gaps=gaps)
    if pairs:
        packet = pairs[0][0][1]
        accel_z = struct.unpack_from("<h", packet, 6)[0] * 0.244
        report("accel_z_near_1g", 800 < accel_z < 1200, accel_z_mg=accel_z, packet=packet.hex())

    # The link drops: the Rust side checks the motors stopped (D21).
    await conn.disconnect()
    await asyncio.sleep(0.3)

    # Reconnect and re-encrypt from the stored bond.
    address, _ = await phone.find_board()
    conn, peer, chars = await phone.connect(address)
    await phone.listen(chars)
    await conn.encrypt()
    report("reencrypted_from_bond", conn.is_encrypted)
    rsp = await phone.command(chars, 0x0004, [30])
    report("bonded_command_after_reconnect", rsp == (0x0004, SUCCESS), rsp=rsp)
    await conn.disconnect()
    await asyncio.sleep(0.3)

    if not WINDOW_CHECKS:
        server.close()
        return

    # The Rust side moves the board's clock past the pairing window at this
    # second link loss. A new phone may connect, but gets no bond and no
    # access (D25).
    other = Phone(Controller("other", link=link, public_address="F0:F1:F2:F3:F4:F6"),
                  address="F0:F1:F2:F3:F4:F6")
    await other.device.power_on()
    address, _ = await other.find_board()
    conn, peer, chars = await other.connect(address)
    try:
        await asyncio.wait_for(conn.pair(), 5)
        paired = "paired"
    except Exception as e:  # noqa: BLE001 - a refusal is fine here
        paired = repr(e)
    code = await refused(
        chars[MAILBOX].write_value(bytes([70]).ljust(20, b"\0"), with_response=True)
    )
    report("no_access_after_window", code == INSUFFICIENT_AUTHENTICATION, code=code,
           pairing=paired)
    await conn.disconnect()
    await asyncio.sleep(0.3)

    # The first phone still reconnects from its bond after the window.
    address, _ = await phone.find_board()
    conn, peer, chars = await phone.connect(address)
    await phone.listen(chars)
    await conn.encrypt()
    rsp = await phone.command(chars, 0x0010, [20])
    report("bonded_after_window", rsp == (0x0010, SUCCESS), rsp=rsp)
    await conn.disconnect()
    await asyncio.sleep(0.3)
    server.close()


# ---- trouble-host 0.8's races on a new link (workarounds (a) and (b)) ------

# The long-term key of a bond the phone holds for the board, and that the
# Rust side may or may not have kept (--bonded-peer).
PEER_LTK = bytes(range(0x10, 0x20))


async def quick_peer(scenario):
    """A phone that acts the instant the link is up, before any GATT
    exchange: bonded-peer encrypts from a bond it holds (as phones do);
    pair-at-once pairs; pair-after-discovery pairs after discovering the
    services (after the board took the link). One check line says what
    happened."""
    from bumble.keys import PairingKeys

    link = LocalLink()
    board = Controller("board", link=link, public_address="00:00:00:00:00:B0")
    phone_ctrl = Controller("phone", link=link, public_address="F0:F1:F2:F3:F4:F5")
    h4 = H4Server(board)
    server = await asyncio.start_server(h4.serve, "127.0.0.1", 0)
    print(server.sockets[0].getsockname()[1], flush=True)
    await asyncio.wait_for(h4.connected.wait(), 30)
    phone = Phone(phone_ctrl)
    await phone.device.power_on()
    address, _ = await phone.find_board()
    if scenario == "bonded-peer":
        await phone.device.keystore.update(
            str(address), PairingKeys(ltk=PairingKeys.Key(value=PEER_LTK))
        )
    # Whether the pairing bonded: Bumble keeps the keys either way, so the
    # flag both sides agreed on is read from the pairing session.
    seen = {}
    manager = phone.device.smp_manager
    on_pairing = manager.on_pairing

    async def spy(session, identity_address, keys):
        seen["bonding"] = session.bonding
        await on_pairing(session, identity_address, keys)

    manager.on_pairing = spy
    conn = await phone.device.connect(address)
    gone = asyncio.Event()
    conn.on("disconnection", lambda *_: gone.set())
    try:
        if scenario == "bonded-peer":
            await asyncio.wait_for(conn.encrypt(), 3.0)
        else:
            if scenario == "pair-after-discovery":
                # The board's GATT server answers only on a link it took.
                await asyncio.wait_for(Peer(conn).discover_services(), 3.0)
            await asyncio.wait_for(conn.pair(), 3.0)
        outcome = "encrypted" if conn.is_encrypted else "not_encrypted"
    except asyncio.TimeoutError:
        outcome = "disconnected" if gone.is_set() else "hang"
    except Exception as e:  # noqa: BLE001 - the refusal is the finding
        outcome = "disconnected" if gone.is_set() else f"refused: {e!r}"
    report(scenario, True, outcome=outcome, bonding=seen.get("bonding"))
    # The link stays up a little, so the board takes it and sees it.
    await asyncio.sleep(1.0)
    if not gone.is_set():
        try:
            await asyncio.wait_for(conn.disconnect(), 3.0)
        except Exception:  # noqa: BLE001 - gone already
            pass
    await asyncio.sleep(0.3)
    server.close()


# ---- the gamepad (Central role) -------------------------------------------

# The report map of the Xbox Wireless Controller (Series X|S) over BLE, as
# published by the xpadneo project (docs/descriptors/xbxs.md); its report 1
# carries X, Y, Z, Rz as 16-bit values from 0 to 65535.
XBOX_SERIES_MAP = bytes.fromhex(
    "05010905a10185010901a10009300931150027ffff0000950275108102c00901a1000932"
    "0935150027ffff0000950275108102c0050209c5150026ff039501750a81021500250075"
    "0695018103050209c4150026ff039501750a810215002500750695018103050109391501"
    "25083500463b016614007504950181427504950115002500350045006500810305091901"
    "290f150025017501950f810215002500750195018103050c0ab200150025019501750181"
    "0215002500750795018103050f09218503a1020997150025017504950191021500250075"
    "04950191030970150025647508950491020950660110550e150026ff0075089501910209"
    "a7150026ff0075089501910265005500097c150026ff00750895019102c0c0"
)


def xbox_report(lx, ly, rx, ry):
    """Report 1 of that map: the four sticks (HID: Y grows pulled back),
    triggers, hat and buttons at rest."""
    return struct.pack("<HHHH", lx, ly, rx, ry) + bytes(8)


async def central():
    from bumble.gatt import (
        GATT_HID_INFORMATION_CHARACTERISTIC,
        GATT_HUMAN_INTERFACE_DEVICE_SERVICE,
        GATT_REPORT_CHARACTERISTIC,
        GATT_REPORT_MAP_CHARACTERISTIC,
        GATT_REPORT_REFERENCE_DESCRIPTOR,
        Characteristic,
        Descriptor,
        Service,
    )

    link = LocalLink()
    board = Controller("board", link=link, public_address="00:00:00:00:00:B0")
    pad_ctrl = Controller("pad", link=link, public_address="F0:F1:F2:F3:F4:F7")
    h4 = H4Server(board)
    server = await asyncio.start_server(h4.serve, "127.0.0.1", 0)
    print(server.sockets[0].getsockname()[1], flush=True)
    await asyncio.wait_for(h4.connected.wait(), 30)

    pad = Device(name="pad", address=hci.Address("F0:F1:F2:F3:F4:F7"),
                 host=Host(pad_ctrl, pad_ctrl))
    pad.keystore = MemoryKeyStore()
    pad.pairing_config_factory = lambda _conn: PairingConfig(
        sc=True, mitm=False, bonding=True,
        identity_address_type=PairingConfig.AddressType.RANDOM,
        delegate=PairingDelegate(io_capability=PairingDelegate.NO_OUTPUT_NO_INPUT),
    )
    report_char = Characteristic(
        GATT_REPORT_CHARACTERISTIC,
        Characteristic.Properties.READ | Characteristic.Properties.NOTIFY,
        Characteristic.READABLE,
        xbox_report(0x8000, 0x8000, 0x8000, 0x8000),
        descriptors=[Descriptor(GATT_REPORT_REFERENCE_DESCRIPTOR, Descriptor.READABLE, bytes([1, 1]))],
    )
    pad.add_service(Service(GATT_HUMAN_INTERFACE_DEVICE_SERVICE, [
        Characteristic(GATT_HID_INFORMATION_CHARACTERISTIC, Characteristic.Properties.READ,
                       Characteristic.READABLE, bytes([0x11, 0x01, 0x00, 0x02])),
        Characteristic(GATT_REPORT_MAP_CHARACTERISTIC, Characteristic.Properties.READ,
                       Characteristic.READABLE, XBOX_SERIES_MAP),
        report_char,
    ]))
    subscribed = asyncio.Event()

    def on_subscription(bearer, notify, _indicate):
        if notify and not subscribed.is_set():
            subscribed.set()
            if FIRST_REPORT:
                # Sent while the CCCD write is being handled, so it reaches
                # the board before the write's response does (a controller
                # that reports at once when enabled).
                from bumble.att import ATT_Handle_Value_Notification

                pad.gatt_server.send_gatt_pdu(bearer, bytes(ATT_Handle_Value_Notification(
                    attribute_handle=report_char.handle,
                    attribute_value=xbox_report(0x8000, 0, 0x8000, 0),
                )))

    report_char.on("subscription", on_subscription)
    encrypted = asyncio.Event()
    connections = asyncio.Queue()
    gone = asyncio.Event()
    pairings = []

    def on_connection(conn):
        conn.on("connection_encryption_change", lambda *a: encrypted.set())
        conn.on("disconnection", lambda *a: gone.set())
        conn.on("pairing", lambda *a: pairings.append(str(conn.peer_address)))
        connections.put_nowait(conn)

    pad.on("connection", on_connection)
    await pad.power_on()
    adv = bytes(AdvertisingData([
        (AdvertisingData.FLAGS, bytes([0x06])),
        (AdvertisingData.COMPLETE_LIST_OF_16_BIT_SERVICE_CLASS_UUIDS, struct.pack("<H", 0x1812)),
        (AdvertisingData.APPEARANCE, struct.pack("<H", 0x03C4)),
        (AdvertisingData.COMPLETE_LOCAL_NAME, b"Bumble Gamepad"),
    ]))
    await pad.start_advertising(advertising_data=adv, auto_restart=False)

    conn = await asyncio.wait_for(connections.get(), 10)
    report_ok = True
    await asyncio.wait_for(encrypted.wait(), 10)
    report("gamepad_encrypted", conn.is_encrypted)
    await asyncio.wait_for(subscribed.wait(), 10)
    report("report_subscribed", True)

    async def send(lx, ly, rx, ry, hold=0.3):
        await pad.notify_subscribers(report_char, xbox_report(lx, ly, rx, ry))
        await asyncio.sleep(hold)

    if FIRST_REPORT:
        # Only the first report, then the gamepad goes away.
        await asyncio.sleep(0.5)
        await conn.disconnect()
        await asyncio.sleep(0.5)
        report("gamepad_gone", True)
        server.close()
        return

    # The Rust side reads the motors after each step from these markers.
    await send(0x8000, 0x8000, 0x8000, 0x8000)
    report("step", True, name="rest")
    await send(0x8000, 0x0000, 0x8000, 0xFFFF)
    report("step", True, name="tank")
    await send(0x8000, 0x8000 - 10, 0x8000, 0x8000 + 10)
    report("step", True, name="dead_zone")
    await send(0x8000, 0x0000, 0x8000, 0x0000)
    report("step", True, name="forward")
    if RESET:
        # The Rust side resets the board now; its power-on reset drops the
        # link (D12), and the board scans again.
        gone.clear()
        report("step", True, name="ready_for_reset")
        await asyncio.wait_for(gone.wait(), 10)
        report("link_dropped_by_reset", True)
        encrypted.clear()
        subscribed.clear()
        await pad.start_advertising(advertising_data=adv, auto_restart=False)
        conn = await asyncio.wait_for(connections.get(), 15)
        await asyncio.wait_for(encrypted.wait(), 10)
        # Re-encrypted from the stored bond: no second pairing.
        report("reencrypted_after_reset", conn.is_encrypted and len(pairings) == 1,
               pairings=len(pairings))
        await asyncio.wait_for(subscribed.wait(), 10)
        await send(0x8000, 0x8000, 0x8000, 0x0000)
        report("step", True, name="after_reset")
    await conn.disconnect()
    await asyncio.sleep(0.5)
    report("gamepad_gone", report_ok)
    server.close()


WINDOW_CHECKS = True
FIRST_REPORT = False
RESET = False


def main():
    global WINDOW_CHECKS, FIRST_REPORT, RESET
    # --first-report: the gamepad sends one report the moment the board
    # subscribes, and nothing after it.
    FIRST_REPORT = "--first-report" in sys.argv
    # --reset: after the steps the Rust side resets the board (it waits for
    # the "ready_for_reset" step); the gamepad advertises again and expects
    # the board back, re-encrypting from the bond.
    RESET = "--reset" in sys.argv
    if os.environ.get("HARNESS_DEBUG"):
        logging.basicConfig(level=logging.DEBUG)
    # --no-window: the board's clock cannot be moved (the twin at real
    # time), so the checks after the pairing window are left out.
    WINDOW_CHECKS = "--no-window" not in sys.argv
    role = sys.argv[1] if len(sys.argv) > 1 else "peripheral"
    scenarios = {
        "peripheral": peripheral,
        "central": central,
        # Workarounds (a) and (b): see quick_peer.
        "bonded-peer": lambda: quick_peer("bonded-peer"),
        "pair-at-once": lambda: quick_peer("pair-at-once"),
        "pair-after-discovery": lambda: quick_peer("pair-after-discovery"),
    }
    if role not in scenarios:
        print(f"unknown role {role}", file=sys.stderr)
        sys.exit(2)
    try:
        asyncio.run(asyncio.wait_for(scenarios[role](), 60))
    except Exception as e:  # noqa: BLE001 - every failure is a failed run
        import traceback

        traceback.print_exc()
        report("harness", False, error=repr(e))
    sys.exit(1 if FAILED else 0)


if __name__ == "__main__":
    main()
