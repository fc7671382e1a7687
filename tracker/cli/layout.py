"""``tracker layout``: the Foxglove / Lichtblick layout for tracker's channels, as a JSON file to import."""


def add_parser(verbs):
    layout = verbs.add_parser(
        "layout", help="write the Foxglove / Lichtblick layout for tracker's channels (JSON)",
        description="Write a Foxglove / Lichtblick layout (leg plots with their bounds, velocities, the "
        "controller's tracking error, the pointing budget, the pass geometry, the 3D hexapod, the map, the "
        "event log) as JSON: to stdout, or to --out. Import it in Foxglove with Layouts -> Import from file, "
        "in Lichtblick with the Layouts sidebar -> Import from file.")
    layout.add_argument("--out", metavar="FILE", help="file to write (default: the layout on stdout)")
    layout.add_argument("--tile-url", metavar="URL",
                        help="map tile server, {z}/{x}/{y} in the URL (default: OpenStreetMap's; 'none': the "
                        "app's built-in map)")
    layout.add_argument("--json", action="store_true",
                        help="with --out: print a JSON report (path, bytes, panels) instead of text")
    layout.set_defaults(run=run)


def run(args, out):
    import json

    from tracker.cli.common import check_outputs
    from tracker.cli.render import dumps
    from tracker.exceptions import ConfigError
    from tracker.files import write_output
    from tracker.record.layout import OSM_TILE_URL, layout_document
    from tracker.text import shown

    check_outputs(args, None, [("--out", args.out)])
    tile_url = OSM_TILE_URL if args.tile_url is None else (None if args.tile_url.lower() == "none" else args.tile_url)
    if tile_url is not None:
        missing = [part for part in ("{z}", "{x}", "{y}") if part not in tile_url]
        if missing or not tile_url.lower().startswith(("http://", "https://")):
            raise ConfigError(f"--tile-url {shown(tile_url, 100, quote=True)}: not a tile URL (http:// or https://, "
                              f"with {{z}}/{{x}}/{{y}}{'; lacks ' + ', '.join(missing) if missing else ''}), or "
                              "'none' for the app's built-in map")
    document = layout_document(tile_url=tile_url)
    text = json.dumps(document, indent=2) + "\n"
    if args.out is None:
        if args.json:
            raise ConfigError("--json: the report is of a file written; give --out FILE (the layout itself is "
                              "JSON on stdout without --out)")
        out.write(text)
        return 0
    write_output(args.out, text)
    panels = sorted(document["configById"])
    if args.json:
        print(dumps({"path": str(args.out), "bytes": len(text.encode()), "panels": panels,
                     "tile_url": tile_url}), file=out)
    else:
        print(f"Wrote the layout to {args.out} ({len(panels)} panels); import it in Foxglove (Layouts -> Import "
              "from file...) or Lichtblick (Layouts sidebar -> Import from file...).", file=out)
    return 0
