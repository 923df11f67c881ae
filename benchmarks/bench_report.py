"""Report size and write time on synthetic output folders of ~5k and ~90k target faces.

    /work/venv/bin/python benchmarks/bench_report.py [--browser]

Builds the folders with tests/data/report_fixture.py (no planner run), then
times write_plots and write_report and prints the report size. With
--browser (and /usr/bin/chromium present) it also times loading report.html
in headless Chromium until the load event and the WebGL canvas exist.
"""

from __future__ import annotations

import argparse
import importlib.util
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _import(path: Path, name: str):
    spec = importlib.util.spec_from_file_location(name, path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    return mod


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--browser", action="store_true", help="also time opening report.html in Chromium")
    args = ap.parse_args()
    fixture = _import(ROOT / "tests" / "data" / "report_fixture.py", "report_fixture")
    from missionplan.report import write_plots, write_report
    from missionplan.report.scene import load_output

    cases = [
        ("~5k faces (30 m, 3 spans, 0.8 m cells)", dict(cell_m=0.8)),
        ("~90k faces (130 m, 5 spans, 26 m wide, 0.5 m cells)",
         dict(length_m=130.0, n_spans=5, cell_m=0.5, deck_width_m=26.0)),
    ]
    with tempfile.TemporaryDirectory() as tmp:
        for label, kw in cases:
            out = Path(tmp) / f"case{len(kw)}"
            t0 = time.perf_counter()
            fixture.build_output_folder(out, **kw)
            t_fix = time.perf_counter() - t0
            folder = load_output(out)
            t0 = time.perf_counter()
            pngs = write_plots(out)
            t_png = time.perf_counter() - t0
            t0 = time.perf_counter()
            html = write_report(out)
            t_html = time.perf_counter() - t0
            size_mb = html.stat().st_size / 1e6
            png_mb = sum(p.stat().st_size for p in pngs) / 1e6
            print(f"{label}: {folder.n_faces} faces, {folder.n_poses} poses, plan.json "
                  f"{(out / 'plan.json').stat().st_size / 1e6:.1f} MB (fixture built in {t_fix:.1f} s)")
            print(f"  write_plots  {t_png:6.2f} s   4 PNGs {png_mb:5.2f} MB")
            print(f"  write_report {t_html:6.2f} s   report.html {size_mb:5.2f} MB")
            if args.browser and Path("/usr/bin/chromium").exists():
                sys.path.insert(0, str(ROOT / "tests" / "missionplan" / "report"))
                from _cdp_client import Browser

                with Browser() as b:
                    for domain in ("Page", "Runtime"):
                        b.call(f"{domain}.enable")
                    t0 = time.perf_counter()
                    b.call("Page.navigate", url=html.resolve().as_uri())
                    while not any(e.get("method") == "Page.loadEventFired" for e in b.events):
                        b.pump(0.05)
                    t_load = time.perf_counter() - t0
                    while not b.evaluate("document.querySelectorAll('#scene3d canvas').length"):
                        b.pump(0.05)
                    t_gl = time.perf_counter() - t0
                print(f"  chromium     load event {t_load:5.2f} s, WebGL scene {t_gl:5.2f} s "
                      "(headless, SwiftShader CPU rendering)")


if __name__ == "__main__":
    main()
