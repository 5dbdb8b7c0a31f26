"""The operator console in a real headless browser (Debian's chromium, driven by Playwright).

The runtime runs the fake orthosis on simulated time (paced so that the page has time to
look); every check is on what the loop logged and acknowledged, never on speed. Set
``KNEESEA_FIGURES=1`` to refresh ``docs/figures/console.png`` from the screenshot.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

from console_rig import chromium_context, console_rig, need_chromium, wait_for
from fake_rig import make_rig

from kneesea.app.console.replay import write_view
from kneesea.runtime import TelemetryWriter, ZeroTorqueMode, read_log

FIGURES = Path(__file__).resolve().parents[3] / "docs" / "figures"


def _collect_errors(page) -> list[str]:
    errors: list[str] = []
    page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
    page.on("pageerror", lambda e: errors.append(str(e)))
    return errors


def _click(page, selector: str) -> None:
    """Click a control after forgetting the page's last answer."""
    page.evaluate("window.kneesea.lastAnswer = null")
    page.click(selector)


def _answer(page, command: str) -> dict:
    """The page's answer to the command just sent (``_click`` cleared the previous one)."""
    return wait_for(
        lambda: page.evaluate(
            f"window.kneesea.lastAnswer && (window.kneesea.lastAnswer.command === '{command}'"
            f" || window.kneesea.lastAnswer.error) ? window.kneesea.lastAnswer : null"
        ),
        f"the answer to {command}",
    )


def test_live_console_plots_switches_refuses_and_stops(tmp_path):
    need_chromium()
    with console_rig(tmp_path, pace=0.3) as cr, chromium_context() as ctx:
        page = ctx.new_page()
        errors = _collect_errors(page)
        page.goto(cr.console.page_url)
        # The token came in the URL fragment and was taken off the address bar.
        assert page.input_value("#token") == cr.console.token
        assert "token" not in page.url

        # The plots update: more draws, later times, points on the torque plot.
        wait_for(lambda: page.evaluate("window.kneesea.draws") > 3, "the first draws")
        t1 = page.evaluate("window.kneesea.lastT")
        wait_for(lambda: page.evaluate("window.kneesea.lastT") > t1 + 0.2, "later cycles")
        assert page.evaluate("window.kneesea.points") > 20
        assert page.locator("#s-verdict").inner_text() in ("ok", "clamp")
        assert errors == []  # the page loaded and runs without a console error

        # Wait for the calibration (a torque mode needs it), then switch mode from the form.
        wait_for(lambda: cr.runtime.calibrated, "the calibration", timeout_s=60)
        page.select_option("#mode-select", "variable-impedance")
        page.fill("#mode-params input[name=stance-stiffness]", "80")
        page.fill("#mode-params input[name=swing-stiffness]", "20")
        _click(page, "#mode-switch")
        ans = _answer(page, "mode")
        assert ans["status"] == 200 and ans["on_time"], ans
        took = cr.row_at(ans["cycle"])
        assert "switch variable-impedance" in took["events"]
        t_switch = took["t_s"]
        # A gait cycle later the orthosis has been through stance (K1) and swing (K2).
        wait_for(lambda: cr.rows.rows[-1]["t_s"] > t_switch + 2.5, "a gait cycle")
        walked = [r for r in cr.rows.rows if r["t_s"] > t_switch + 0.5]
        assert {r["mode"] for r in walked} == {"variable-impedance"}
        assert {r["phase"] for r in walked} == {"stance", "swing"}
        assert {80.0, 20.0} <= {r["stiffness_nm_per_rad"] for r in walked}
        wait_for(lambda: page.locator("#s-mode").inner_text() == "variable-impedance", "the mode")
        wait_for(lambda: page.locator("#n-phase").inner_text() in ("stance", "swing"), "a phase")
        page.screenshot(path=str(tmp_path / "console.png"))
        if os.environ.get("KNEESEA_FIGURES"):
            shutil.copy(tmp_path / "console.png", FIGURES / "console.png")

        # A command with a wrong token is refused by the server, and nothing changes.
        page.fill("#token", "not-the-token")
        page.select_option("#mode-select", "trajectory")
        _click(page, "#mode-switch")
        ans = _answer(page, "mode")
        assert ans["status"] == 401 and "token" in ans["error"]
        assert "token" in page.locator("#result").inner_text()
        status = page.evaluate("fetch('/api/estop', {method: 'POST'}).then(r => r.status)")
        assert status == 401
        n = len(cr.rows.rows)
        wait_for(lambda: len(cr.rows.rows) > n + 40, "more cycles")
        assert all(
            r["mode"] == "variable-impedance" and not r["estop"] for r in cr.rows.rows[n - 5 :]
        )
        page.fill("#token", cr.console.token)

        # The e-stop from the space bar: a safe stop latched in the first cycle after it arrived.
        page.evaluate("window.kneesea.lastAnswer = null")
        page.keyboard.press("Space")  # anywhere on the page
        ans = _answer(page, "estop")
        assert ans["status"] == 200 and ans["on_time"], ans
        took = cr.row_at(ans["cycle"])
        assert took["verdict"] == "safe-stop" and "estop" in took["reasons"].split("|")
        before = [r for r in cr.rows.rows if r["cycle"] <= ans["received_after_cycle"]]
        assert before and all(r["verdict"] != "safe-stop" for r in before)
        after = [r for r in cr.rows.rows if r["cycle"] > ans["received_after_cycle"]]
        assert after[0]["cycle"] == ans["cycle"]  # the very next cycle acted on it
        assert all(r["motor_velocity_cmd_rad_s"] != r["motor_velocity_cmd_rad_s"] for r in after)
        banner = page.locator("#banner")
        wait_for(lambda: "SAFE STOP" in banner.inner_text(), "the page's safe-stop banner")
        assert "estop" in banner.inner_text()
        page.screenshot(path=str(tmp_path / "console-stopped.png"))

        # Restart is offered only when the supervisor would try it: not while the e-stop is
        # pressed (tests/app/console/test_console_api.py restarts, on a still leg).
        wait_for(lambda: "pressed" in page.locator("#restart-why").inner_text(), "the refusal")
        assert page.locator("#restart").is_disabled()
        page.click("#release")
        wait_for(lambda: page.locator("#restart").is_enabled(), "the restart button")
        wait_for(lambda: not cr.rows.rows[-1]["estop"], "the release in the loop")
        # The only errors the page logged are the browser's notes of the refused commands.
        assert [e for e in errors if "401" not in e] == []
    assert (tmp_path / "console.png").stat().st_size > 10_000


def test_replay_page_draws_a_recorded_log(tmp_path):
    need_chromium()
    rig = make_rig(walk=True)
    log = tmp_path / "log"
    writer = TelemetryWriter(log, config={"test": "replay"})
    writer.open()
    rig.runtime.telemetry = writer
    rig.runtime.at(4.5, lambda rt: rt.set_estop(True))
    rig.runtime.run(5.0, mode=ZeroTorqueMode(), calibrate=True)
    writer.close()
    df = read_log(log)
    view = write_view(log, tmp_path / "view")
    with chromium_context() as ctx:
        page = ctx.new_page()
        errors = _collect_errors(page)
        page.goto(view.page.as_uri())
        wait_for(lambda: page.evaluate("window.kneesea.draws") >= 1, "the first draw")
        assert page.evaluate("window.kneesea.lastT") == df["t_s"].iloc[-1]
        assert page.evaluate("window.kneesea.points") > 100
        assert "SAFE STOP" in page.locator("#banner").inner_text()
        assert page.locator("#controls").is_hidden() and page.locator("#estop").is_hidden()
        # The slider moves the cursor: at 2 s the orthosis was calibrating, not stopped.
        page.locator("#slider").evaluate(
            "(el) => { el.value = 2.0; el.dispatchEvent(new Event('input')); }"
        )
        wait_for(lambda: abs(page.evaluate("window.kneesea.lastT") - 2.0) < 0.01, "2 s")
        assert page.locator("#s-verdict").inner_text() != "safe-stop"
        assert page.locator("#banner").is_hidden()
        page.screenshot(path=str(tmp_path / "replay.png"))
        assert errors == []
