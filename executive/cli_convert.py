"""`bcov-mission convert`: a GeoJSON site to a TOML mission in its local metric frame, once."""

from __future__ import annotations

from pathlib import Path

import typer

from executive.cli_common import fail, handles_errors

__all__ = ["register", "write_geojson"]


def write_geojson(path: Path, doc: dict) -> None:
    """Write a GeoJSON document (exit 2 with the file named when it cannot be written)."""
    import json

    try:
        path.write_text(json.dumps(doc) + "\n", encoding="utf-8")
    except OSError as exc:
        fail(f"{path}: cannot write GeoJSON: {exc.strerror or exc}")


@handles_errors
def convert_cmd(
    site: Path = typer.Argument(..., help="GeoJSON site (FeatureCollection).", metavar="SITE.geojson", show_default=False),
    output: Path = typer.Option(..., "-o", "--output", help="TOML mission to write ('-': standard output).", metavar="OUT.toml"),
) -> None:
    """Convert a GeoJSON site to a TOML mission in local metres (the frame origin is in its header)."""
    from planner.mission import load_site
    from planner.mission_toml import dumps

    s = load_site(site)
    if s.frame is None:
        fail(f"{site}: is a TOML mission already (convert reads GeoJSON sites)")
    f = s.frame
    comment = (
        f"Converted from {site.name} by bcov-mission convert.\n"
        f"Local frame: x east, y north, metres; origin (0, 0) at lon {f.origin[0]!r}, lat {f.origin[1]!r} (WGS84).\n"
        f"Site coordinates were in {f.crs}; back to WGS84 with pyproj from:\n"
        f"  {f.proj}"
    )
    text = dumps(s.mission, comment)
    if str(output) == "-":
        typer.echo(text, nl=False)
        return
    try:
        output.write_text(text, encoding="utf-8")
    except OSError as exc:
        fail(f"{output}: cannot write: {exc.strerror or exc}")
    typer.echo(f"wrote {output}: {len(s.mission.objects)} objects, frame origin lon {f.origin[0]!r}, lat {f.origin[1]!r}")


def register(app: typer.Typer) -> None:
    app.command("convert")(convert_cmd)
