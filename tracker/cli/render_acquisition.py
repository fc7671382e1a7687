"""The acquisition's lines of ``tracker plan``'s text: the scan and the two verdicts (tracker.plan.verdicts)."""


def acquisition_lines(summary):
    """Return the lines on the acquisition block of a plan summary (none without one)."""
    a = summary.get("acquisition")
    if not a:
        return []
    out = []
    scan = a["scan"]
    if scan and scan["planned"]:
        def after(key, q):
            return f"{q} after {scan[key]:.2f} s" if scan[key] is not None else f"never {q}"

        region = scan["region"]
        out.append(f"Acquire: {scan['pattern']} scan from {scan['start_utc'][11:]} to {scan['end_utc'][11:]} "
                   f"({scan['duration_s']:.2f} s, {scan['samples']} samples) of {region['region_mrad'][0]:.2f} x "
                   f"{region['region_mrad'][1]:.2f} mrad (the {region['k_sigma']:g}-sigma region, "
                   f"{region['orientation_deg']:+.1f} deg from along-track), lines {scan['line_spacing_mrad']:.2f} "
                   f"mrad apart, {scan['frames']} frames: covers {100 * scan['coverage']:.1f} %, P(detect) "
                   f"{after('time_to_p50_s', 0.5)}, {after('time_to_p90_s', 0.9)}, {scan['p_detect']:.4f} at its "
                   f"end" + (f" (slowed down {scan['slowdowns']} time(s) for the legs)" if scan["slowdowns"] else "")
                   + ".")
    out.append(f"Verdict (acquisition): {a['acquisition']['verdict']}.")
    out.append(f"Verdict (tracking): {a['tracking']['verdict']}.")
    return out


def with_acquisition(text, summary):
    """Return ``tracker plan``'s text with the acquisition's lines before its ``Wrote ...`` line (the file written,
    whose path may hold anything, line feeds included), or after the text when it has none."""
    lines = acquisition_lines(summary)
    if not lines:
        return text
    wrote = text.rfind("\nWrote ")
    if wrote < 0:
        return "\n".join([text] + lines)
    return "\n".join([text[:wrote]] + lines) + text[wrote:]
