"""``musclepipe view FILE [--web] [--port N] [--grpc-port N] [--open]``: a thin layer over
:func:`musclepipe.analysis.recording.view` (the viewer process, its ports and signals live there)."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from musclepipe.errors import MusclepipeError

# the defaults are the viewer module's (imported in the command: it brings pandas, and --help stays fast)


def view(
    file: Path = typer.Argument(..., help="a .rrd recording (musclepipe run/sweep --rrd)"),
    web: bool = typer.Option(False, "--web", help="serve the web viewer instead of opening the native one "
                                                  "(headless machines); prints the link that loads the recording"),
    port: Optional[int] = typer.Option(None, "--port", min=1, max=65535,
                                       help="web viewer's HTTP port (with --web; default 9090)"),
    grpc_port: Optional[int] = typer.Option(None, "--grpc-port", min=1, max=65535,
                                            help="port of the gRPC server holding the recording (with --web; "
                                                 "default 9876)"),
    open_browser: bool = typer.Option(False, "--open", help="with --web: also open the link in a browser"),
) -> None:
    """Open a recording in the rerun viewer (native, or with --web served on 127.0.0.1 until Ctrl-C
    or SIGTERM, which stop the viewer too)."""
    from musclepipe.analysis.recording import view as _view
    from musclepipe.analysis.recording.viewer import GRPC_PORT, WEB_PORT

    def announce(url: str) -> None:
        typer.echo(f"serving {file} at {url}  (Ctrl-C to stop)")
        if open_browser:
            import webbrowser

            webbrowser.open(url)

    try:
        code = _view(file, web=web, port=WEB_PORT if port is None else port,
                     grpc_port=GRPC_PORT if grpc_port is None else grpc_port, announce=announce)
    except MusclepipeError as exc:
        typer.echo(f"error: {exc}", err=True)
        raise typer.Exit(2)
    raise typer.Exit(int(code or 0))


def register(app: typer.Typer) -> None:
    app.command("view")(view)
