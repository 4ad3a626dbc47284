"""``dlcc gateway-sim``: serve a virtual gateway on a new pseudo-terminal until SIGINT/SIGTERM."""

from __future__ import annotations

import signal
import sys
import threading

import typer


def register(app: typer.Typer) -> None:
    """Add the ``gateway-sim`` command to the ``dlcc`` Typer app."""

    @app.command("gateway-sim", epilog="Example: dlcc gateway-sim --id 1 --dof 2 (prints the /dev/pts/N to deploy to)")
    def gateway_sim(
        device_id: int = typer.Option(1, "--id", help="Bus id of the virtual gateway (0..252)."),
        realtime: bool = typer.Option(False, "--realtime", help="Pace runs to wall-clock time."),
        baudrate: int = typer.Option(1_000_000, "--baudrate", help="Nominal baud rate (a pty ignores it)."),
        dof: int = typer.Option(2, "--dof", help="Joints of the simulated arm attached to the gateway."),
        capacity: int = typer.Option(1 << 20, "--capacity", help="Controller slot capacity (bytes)."),
        max_packet: int = typer.Option(
            1024, "--max-packet", help="Largest instruction packet accepted (bytes)."
        ),
    ) -> None:
        """Open a pseudo-terminal, print `listening on /dev/pts/K`, and serve the control table."""
        from app.gateway.virtual import VirtualGateway

        if not 0 <= device_id <= 252:
            raise typer.BadParameter("--id must be 0..252")
        gw = VirtualGateway(
            device_id=device_id, dof=dof, slot_capacity=capacity, max_packet=max_packet, realtime=realtime
        )
        done = threading.Event()

        def _stop(signum: int, frame: object) -> None:
            done.set()

        signal.signal(signal.SIGINT, _stop)
        signal.signal(signal.SIGTERM, _stop)
        gw.start()
        print(f"listening on {gw.port}", flush=True)
        print(
            f"id={device_id} dof={dof} baudrate={baudrate} realtime={realtime}", file=sys.stderr, flush=True
        )
        try:
            while not done.wait(0.2):
                pass
        finally:
            gw.close()
