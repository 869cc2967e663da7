"""BLE link through bleak: a UART-style bridge (default: the Nordic UART Service).

bleak is async; the rest of the driver is not. The link runs its own event loop on
its own thread, and every public method hands a coroutine to that loop and waits,
so there is exactly one loop for the client's whole life (bleak wants that).
Writes are chunked to the negotiated MTU and always pass ``response=`` explicitly;
notifications are queued as bytes and the channel reassembles them into lines.
"""

from __future__ import annotations

import asyncio
import contextlib
import threading
from urllib.parse import unquote, urlsplit

from bleak import BleakClient, BleakScanner

from psychotact.errors import DeviceError, InputError
from psychotact.stim.profile import DeviceProfile
from psychotact.stim.transport import LinkLost

ATT_HEADER = 3  # bytes of an ATT write's MTU taken by the opcode and handle
MIN_MTU = 23  # the BLE default when nothing better was negotiated


def parse_ble_url(url: str) -> tuple[str | None, str | None]:
    """``ble://AA:BB:..`` -> (address, None); ``ble://name=Tactility`` -> (None, name)."""
    parts = urlsplit(url)
    target = unquote(url[len("ble://") :] if url.startswith("ble://") else parts.netloc)
    if target.startswith("name="):
        name = target[len("name=") :]
        if not name:
            raise InputError("empty device name", where=url)
        return None, name
    if not target:
        raise InputError("no BLE address (ble://ADDRESS or ble://name=NAME)", where=url)
    return target, None


class BleLink:
    device = None
    fresh = False

    def __init__(self, url: str, profile: DeviceProfile) -> None:
        self.description = url
        self.profile = profile
        self.address, self.name = parse_ble_url(url)
        self._cond = threading.Condition()
        self._rx = bytearray()
        self._lost: str | None = None
        self._loop = asyncio.new_event_loop()
        self._thread = threading.Thread(target=self._loop.run_forever, name="stim-ble", daemon=True)
        self._thread.start()
        self._client: BleakClient | None = None
        self._chunk = MIN_MTU - ATT_HEADER
        try:
            self._call(self._connect(), profile.ble.connect_timeout_s + 5.0)
        except BaseException:
            self._stop_loop()
            raise

    # -- running coroutines on our loop --------------------------------------------
    def _call(self, coro, timeout: float):
        future = asyncio.run_coroutine_threadsafe(coro, self._loop)
        try:
            return future.result(timeout)
        except TimeoutError as e:
            future.cancel()
            raise DeviceError(
                f"BLE operation timed out after {timeout:g} s ({self.description})"
            ) from e

    async def _connect(self) -> None:
        ble = self.profile.ble
        try:
            if self.address:
                device = await BleakScanner.find_device_by_address(
                    self.address, timeout=ble.connect_timeout_s
                )
            else:
                assert self.name is not None  # parse_ble_url gives an address or a name
                device = await BleakScanner.find_device_by_name(
                    self.name, timeout=ble.connect_timeout_s
                )
        except Exception as e:  # no adapter, no BlueZ/D-Bus, permissions: one line, not a trace
            raise DeviceError(
                f"cannot scan for BLE devices ({self.description}): {type(e).__name__}: {e}"
            ) from e
        if device is None:
            raise DeviceError(
                f"no BLE device {self.address or self.name!r} found ({self.description})"
            )
        client = BleakClient(
            device, disconnected_callback=self._on_disconnect, timeout=ble.connect_timeout_s
        )
        try:
            await client.connect()
            await client.start_notify(ble.notify_uuid, self._on_notify)
        except Exception as e:
            raise DeviceError(f"cannot connect to BLE stimulator {self.description}: {e}") from e
        self._client = client
        mtu = getattr(client, "mtu_size", MIN_MTU) or MIN_MTU
        self._chunk = max(1, mtu - ATT_HEADER)

    def _on_notify(self, _characteristic: object, data: bytearray) -> None:
        with self._cond:
            self._rx += data
            self._cond.notify_all()

    def _on_disconnect(self, _client: object) -> None:
        with self._cond:
            self._lost = self._lost or "BLE device disconnected"
            self._cond.notify_all()

    async def _write(self, data: bytes) -> None:
        assert self._client is not None
        ble = self.profile.ble
        for i in range(0, len(data), self._chunk):
            await self._client.write_gatt_char(
                ble.write_uuid, data[i : i + self._chunk], response=ble.write_with_response
            )

    # -- Link ------------------------------------------------------------------------
    def write(self, data: bytes) -> None:
        if self._lost:
            raise LinkLost(f"stimulator link lost: {self._lost}")
        try:
            self._call(self._write(data), self.profile.link.reply_timeout_ms / 1000.0 + 5.0)
        except Exception as e:
            raise LinkLost(f"BLE write failed ({self.description}): {e}") from e

    def read(self, timeout_s: float) -> bytes:
        with self._cond:
            if not self._rx and not self._lost:
                self._cond.wait(timeout_s)
            if self._rx:
                out, self._rx = bytes(self._rx), bytearray()
                return out
            if self._lost:
                raise LinkLost(f"stimulator link lost: {self._lost}")
            return b""

    def close(self) -> None:
        with self._cond:
            self._lost = self._lost or "closed"
            self._cond.notify_all()
        client, self._client = self._client, None
        if client is not None and self._loop.is_running():
            with contextlib.suppress(Exception):  # a device already gone cannot be told goodbye
                self._call(client.disconnect(), 5.0)
        self._stop_loop()

    def _stop_loop(self) -> None:
        if self._loop.is_running():
            self._loop.call_soon_threadsafe(self._loop.stop)
        if self._thread is not threading.current_thread():
            self._thread.join(timeout=5.0)
        if not self._loop.is_running():
            self._loop.close()
