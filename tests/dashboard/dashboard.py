"""The dashboard in a real headless Chromium (Playwright for Python driving Debian's chromium),
against a real `phevlab serve` with a real `phevlab work` that `tests/it/dashboard.rs` started.

It submits campaigns/quick.yaml through the form, watches it finish, checks the summary table
cell by cell against GET /v1/campaigns/{id}/summary (formatted with the page's own rounding
rules), opens a failed job's error and retries it, cancels a campaign, checks that a campaign
named <script>alert(1)</script> renders as text, that the read-only token cannot submit,
cancel or retry, downloads summary.json, and saves screenshots of every page at 1280x800 and on
a phone. It measures the time from a job's completion (as the coordinator stamped the worker's
post) to the page showing it, and every page's weight (bytes, requests).

    python dashboard.py --url URL --submit-token T --read-token R --campaign quick.yaml --out DIR

Exit status 0 when every check holds; the last line says how many held.
"""

import argparse
import json
import os
import re
import statistics
import sys
import time
import urllib.request
from decimal import ROUND_HALF_UP, Decimal
from pathlib import Path

from playwright.sync_api import expect, sync_playwright

DESKTOP = {"width": 1280, "height": 800}
PHONE = {"width": 390, "height": 844}
SCRIPT_NAME = "<script>alert(1)</script>"

# The summary table's columns as campaign.js draws them: (statistic, pick, decimals).
SUMMARY_COLUMNS = [
    ("mpge", "median", 1),
    ("mpge", "range", 1),
    ("mpg", "median", 1),
    ("utility_factor", "median", 3),
    ("energy_mj", "median", 1),
    ("fuel_g", "median", 0),
    ("battery_kwh", "median", 2),
    ("mpge_gain_percent", "median", 1),
]
MODE_LABEL = {"route_by_route": "Route by route", "grouped": "Grouped"}

# Records, after the frame that paints it, every new text of #jobs-done (the campaign page's
# count of done jobs) with the summary rows known then: [text, ms since the epoch, known rows].
OBSERVE_DONE = """
window.__doneSeen = [];
new MutationObserver(() => {
  const el = document.getElementById("jobs-done");
  if (!el) return;
  requestAnimationFrame(() => {
    const text = el.textContent;
    const known = document.querySelectorAll("#summary-table tbody tr[data-pending='0']").length;
    const seen = window.__doneSeen;
    const last = seen[seen.length - 1];
    if (!last || last[0] !== text || last[2] !== known) seen.push([text, Date.now(), known]);
  });
}).observe(document, { subtree: true, childList: true, characterData: true, attributes: true });
// Cumulative layout shift (Chromium's layout-shift entries), not counting shifts right after
// the user's own input.
window.__cls = 0;
window.__shifts = [];
new PerformanceObserver((list) => {
  for (const entry of list.getEntries()) {
    if (entry.hadRecentInput) continue;
    window.__cls += entry.value;
    const what = (entry.sources || []).map((s) => {
      const n = s.node;
      const name = n ? (n.id ? `#${n.id}` : `${n.nodeName}.${n.className || ""}`) : "?";
      return `${name} y ${Math.round(s.previousRect.y)}->${Math.round(s.currentRect.y)}`
        + ` h ${Math.round(s.previousRect.height)}->${Math.round(s.currentRect.height)}`;
    });
    window.__shifts.push(`${entry.value.toFixed(4)} ${what.join("; ")}`);
  }
}).observe({ type: "layout-shift", buffered: true });
"""

# True once the summary table has some rows known and some waiting, or the campaign is done.
PARTLY_FILLED = """() => {
  const rows = document.querySelectorAll("#summary-table tbody tr");
  const waiting = document.querySelectorAll("#summary-table tbody tr[data-pending='1']").length;
  return document.querySelector("main").dataset.state === "done"
    || (rows.length > 0 && waiting > 0 && waiting < rows.length);
}"""


class Failed(Exception):
    pass


class Run:
    def __init__(self, args):
        self.args = args
        self.url = args.url.rstrip("/")
        self.out = Path(args.out)
        self.out.mkdir(parents=True, exist_ok=True)
        self.passed = []
        self.page_errors = []
        self.dialogs = []
        self.weights = []

    def check(self, ok, what):
        if not ok:
            raise Failed(what)
        self.passed.append(what)
        print(f"ok: {what}", flush=True)

    def api_bytes(self, path):
        request = urllib.request.Request(
            self.url + path, headers={"Authorization": f"Bearer {self.args.submit_token}"}
        )
        with urllib.request.urlopen(request, timeout=30) as response:
            return response.read()

    def api(self, path):
        return json.loads(self.api_bytes(path))

    def watch(self, page):
        page.on("pageerror", lambda e: self.page_errors.append(str(e)))
        page.on("dialog", lambda d: (self.dialogs.append(d.message), d.dismiss()))

    def context(self, browser, viewport, token=None, **extra):
        ctx = browser.new_context(
            viewport=viewport, locale="en-US", timezone_id="America/New_York", **extra
        )
        if token:
            # Stands for the user having signed in once in this tab.
            ctx.add_init_script(f"sessionStorage.setItem('phevlab.token', {json.dumps(token)});")
        return ctx

    def shot(self, page, name):
        path = self.out / f"{name}.png"
        page.screenshot(path=str(path), full_page=True)
        print(f"screenshot: {path}", flush=True)

    def ready(self, page, timeout=60_000):
        page.wait_for_selector("main[data-ready='1']", timeout=timeout)

    def load_figures(self, page):
        """Scrolls every lazily loaded figure into view and waits until each has loaded."""
        for img in page.locator(".figures img").all():
            img.scroll_into_view_if_needed()
        self.wait_until(
            page,
            "[...document.querySelectorAll('.figures img')].every(i => i.complete && i.naturalWidth > 0)",
            30_000,
            "every figure to load",
        )
        page.evaluate("window.scrollTo(0, 0)")

    def wait_until(self, page, script, timeout_ms, what):
        """Polls `script` in the page until it is true. (Not `wait_for_function`: Playwright
        polls that with an eval inside the page, which the dashboard's CSP rightly refuses.)"""
        deadline = time.monotonic() + timeout_ms / 1000
        while not page.evaluate(script):
            if time.monotonic() > deadline:
                raise Failed(f"waited {timeout_ms / 1000:.0f} s for {what}")
            page.wait_for_timeout(50)

    # ---- the steps -------------------------------------------------------------------------

    def sign_in(self, page, token):
        page.goto(self.url + "/ui/")
        page.fill("#token", token)
        page.click("form.signin button[type=submit]")
        self.ready(page)

    def submit_text(self, page, text, source="campaign.yaml"):
        page.goto(self.url + "/ui/submit")
        self.ready(page)
        page.fill("#spec-text", text)
        page.fill("#source", source)
        page.click("#submit")
        page.wait_for_url(re.compile(r".*/ui/campaigns/\d+$"))
        self.ready(page)
        return int(page.url.rsplit("/", 1)[1])

    def run(self):
        # CI runs this beside the other tests on two cores: wait on the page's state generously.
        expect.set_options(timeout=30_000)
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=self.args.chromium, headless=True)
            try:
                self.steps(browser)
            finally:
                browser.close()

    def steps(self, browser):
        args = self.args
        ctx = self.context(browser, DESKTOP)
        ctx.add_init_script(OBSERVE_DONE)
        page = ctx.new_page()
        self.watch(page)

        # Sign in once: the token goes to session storage and a header, never the URL.
        page.goto(self.url + "/ui/")
        expect(page.locator("#token")).to_be_visible()
        self.shot(page, "signin-desktop")
        page.fill("#token", args.submit_token)
        page.click("form.signin button[type=submit]")
        self.ready(page)
        self.check(page.locator(".role").inner_text() == "Submit role", "signed in with the submit role")
        self.check(args.submit_token not in page.url, "the token is not in the URL")

        # A spec out of range: the 422 with its field path and range, shown as the service said.
        quick = Path(args.campaign).read_text()
        page.goto(self.url + "/ui/submit")
        self.ready(page)
        bad = quick.replace("gamma: 0.3", "gamma: 7")
        page.set_input_files("#spec-file", {"name": "quick.yaml", "mimeType": "application/yaml", "buffer": bad.encode()})
        expect(page.locator("#source")).to_have_value("quick.yaml")
        page.click("#submit")
        problem = page.locator("#result .problem")
        expect(problem).to_be_visible()
        self.check(problem.locator(".problem-status").inner_text().startswith("422"), "a bad spec is answered 422")
        self.check(problem.locator("code.field").inner_text() == "gamma", "the 422 names the field path gamma")
        self.check("[0, 1]" in problem.locator(".problem-detail").inner_text(), "the 422 shows the allowed range [0, 1]")
        self.shot(page, "submit-error-desktop")

        # quick.yaml through the form (the file input), then watched to the end.
        page.set_input_files("#spec-file", args.campaign)
        expect(page.locator("#spec-text")).to_have_value(quick)
        started = time.time()
        page.click("#submit")
        page.wait_for_url(re.compile(r".*/ui/campaigns/\d+$"))
        quick_id = int(page.url.rsplit("/", 1)[1])
        self.ready(page)
        page.wait_for_selector("#summary-table tbody tr", timeout=30_000)
        mid_rows = page.locator("#summary-table tbody tr").count()
        page.wait_for_selector("main[data-state='running']", timeout=60_000)
        self.shot(page, "campaign-running-desktop")
        self.wait_until(page, PARTLY_FILLED, 300_000, "the summary table to fill in")
        if page.locator("main").get_attribute("data-state") != "done":
            self.shot(page, "campaign-filling-desktop")
        page.wait_for_selector("main[data-state='done']", timeout=300_000)
        page.wait_for_selector("#summary-table tbody tr[data-pending='0']")
        self.wait_until(
            page,
            "document.querySelectorAll(\"#summary-table tbody tr[data-pending='1']\").length === 0",
            30_000,
            "every summary row to be known",
        )
        print(f"quick.yaml: done {time.time() - started:.1f} s after the form was submitted", flush=True)
        self.check(True, f"quick.yaml submitted through the form ran to done (campaign {quick_id})")
        self.completion_latency(page, quick_id)
        cls = page.evaluate("window.__cls")
        print(f"MEASURED cumulative layout shift while quick.yaml ran: {cls:.4f}", flush=True)
        for shift in page.evaluate("window.__shifts"):
            print(f"layout shift: {shift}", flush=True)
        self.check(cls < 0.1, f"nothing moved while the page updated (layout shift {cls:.4f} < 0.1)")

        # The summary table, number by number, against /summary.
        summary = self.api(f"/v1/campaigns/{quick_id}/summary")
        rows = page.eval_on_selector_all(
            "#summary-table tbody tr",
            "rows => rows.map(r => [r.dataset.key, [...r.cells].map(c => c.textContent)])",
        )
        self.check(len(rows) == len(summary["cells"]) == mid_rows, f"the summary table has the {len(rows)} rows of /summary, from the start")
        compared = 0
        by_key = dict(rows)
        for cell in summary["cells"]:
            key = f"{cell['frequency']}/{cell['mode']}"
            shown = by_key.get(key)
            if shown is None:
                raise Failed(f"summary row {key} missing on the page")
            expected = [str(cell["frequency"]), MODE_LABEL[cell["mode"]]] + [
                formatted(cell, stat, pick, digits) for stat, pick, digits in SUMMARY_COLUMNS
            ]
            if shown != expected:
                raise Failed(f"summary row {key}: page {shown} != /summary {expected}")
            compared += len(expected) - 2
        self.check(compared > 0, f"the summary table equals /summary number by number ({compared} numbers)")

        # Downloads: summary.json through the page equals the API's file.
        with page.expect_download() as info:
            page.click("a.download:text-is('summary.json')")
        saved = self.out / "downloaded-summary.json"
        info.value.save_as(saved)
        self.check(saved.read_bytes() == self.api_bytes(f"/v1/campaigns/{quick_id}/files/summary.json"), "summary.json downloaded through the page equals the API's")
        saved.unlink()
        self.load_figures(page)
        self.shot(page, "campaign-done-desktop")

        # One variation: its regions for both modes as the API has them.
        page.goto(f"{self.url}/ui/campaigns/{quick_id}/variations/0")
        self.ready(page)
        variation = self.api(f"/v1/campaigns/{quick_id}/variations/0")
        shown_regions = page.locator("table.regions tbody tr").count()
        self.check(shown_regions == len(variation["regions"]), f"variation 0 shows its {shown_regions} regions")
        first = variation["regions"][0]
        energy = page.locator("table.regions tbody tr").first.locator("td").nth(2).inner_text()
        self.check(energy == fmt(first["energy_mj"], 1), "a region's energy is shown as the API has it")
        self.shot(page, "variation-desktop")

        # The sample week and its traces.
        page.goto(f"{self.url}/ui/campaigns/{quick_id}/sample")
        self.ready(page)
        sample_rows = self.api_bytes(f"/v1/campaigns/{quick_id}/files/sample.csv").decode().strip().count("\n")
        self.check(page.locator("table.sample tbody tr").count() == sample_rows, f"the sample week shows its {sample_rows} rows")
        self.load_figures(page)
        self.check(page.locator(".figures img").count() >= 1, "the sample's SoC traces are shown")
        self.shot(page, "sample-desktop")

        # A job that fails for real (the worker reports it through the fail endpoint): its error
        # opened on the page, then retried.
        failing = self.submit_text(page, "trivial: {name: fails, jobs: 3, work_ms: 200, fail: [1]}\n")
        page.wait_for_selector("main[data-state='failed']", timeout=60_000)
        failure = page.locator("details.failure").first
        expect(failure).to_be_visible()
        self.check(not failure.locator(".error-text").is_visible(), "a failed job's error starts folded")
        failure.locator("summary").focus()
        page.keyboard.press("Enter")
        error_text = failure.locator(".error-text")
        expect(error_text).to_be_visible()
        api_error = self.api(f"/v1/campaigns/{failing}/jobs?state=failed")["jobs"][0]["error"]
        self.check(error_text.inner_text() == api_error and "configured to fail" in api_error, "a failed job's error opens (keyboard) and reads as the worker reported it")
        self.shot(page, "campaign-failed-desktop")
        page.click("#retry")
        expect(page.locator(".failed .ok")).to_contain_text("1 failed job(s) queued again")
        deadline = time.monotonic() + 30
        while True:
            again = self.api(f"/v1/campaigns/{failing}/jobs?state=failed")["jobs"]
            if len(again) == 1 and again[0]["attempts"] == 2:
                break
            if time.monotonic() > deadline:
                raise Failed(f"the retried job did not fail again on attempt 2: {again}")
            page.wait_for_timeout(100)
        self.check(True, "retry re-ran the failed job (attempt 2)")

        # Cancel a running campaign through the dialog; the workers table shows its lease.
        slow = self.submit_text(page, "trivial: {name: slow, jobs: 20, work_ms: 4000}\n")
        page.wait_for_selector("table.workers tbody tr", timeout=30_000)
        self.check("s ago" in page.locator("table.workers tbody tr").first.inner_text(), "the worker holding the lease shows with its last heartbeat")
        self.shot(page, "campaign-live-desktop")
        page.click("#cancel")
        expect(page.locator("#cancel-dialog")).to_be_visible()
        self.shot(page, "cancel-dialog-desktop")
        page.click("#confirm-cancel")
        page.wait_for_selector("main[data-state='cancelled']", timeout=30_000)
        self.check(self.api(f"/v1/campaigns/{slow}")["state"] == "cancelled", "cancel through the page cancelled the campaign")

        # A campaign called <script>alert(1)</script>: text, everywhere, and nothing runs.
        script_id = self.submit_text(page, f"trivial: {{name: {json.dumps(SCRIPT_NAME)}, jobs: 1}}\n")
        self.check(page.locator("#campaign-name").inner_text() == SCRIPT_NAME, "the <script> name renders as text on its page")
        page.goto(self.url + "/ui/")
        self.ready(page)
        link = page.locator(f"table.campaigns a[href='/ui/campaigns/{script_id}']")
        self.check(link.inner_text() == SCRIPT_NAME, "the <script> name renders as text in the list")
        scripts = page.evaluate("document.querySelectorAll('script').length")
        self.check(scripts == 1 and not self.dialogs, "no script was injected and no dialog opened")
        self.shot(page, "campaigns-desktop")

        # The read-only token: it watches, and cannot submit, cancel or retry.
        ro = self.context(browser, DESKTOP)
        ro_page = ro.new_page()
        self.watch(ro_page)
        self.sign_in(ro_page, args.read_token)
        self.check(ro_page.locator(".role").inner_text() == "Read-only", "signed in read-only")
        before = len(self.api("/v1/campaigns"))
        ro_page.goto(self.url + "/ui/submit")
        self.ready(ro_page)
        self.check(ro_page.locator("#submit").is_disabled() and ro_page.locator("#readonly-note").is_visible(), "the read-only token's submit form is disabled and says why")
        status = ro_page.evaluate(
            """async (spec) => (await fetch('/v1/campaigns', {method: 'POST', body: spec,
                 headers: {'Content-Type': 'application/yaml',
                           Authorization: 'Bearer ' + sessionStorage.getItem('phevlab.token')}})).status""",
            "trivial: {name: sneaky, jobs: 1}\n",
        )
        self.check(status == 403 and len(self.api("/v1/campaigns")) == before, "a submission with the read-only token is refused 403 and stores nothing")
        self.shot(ro_page, "submit-readonly-desktop")
        ro_page.goto(f"{self.url}/ui/campaigns/{failing}")
        self.ready(ro_page)
        self.check(ro_page.locator("#cancel").is_hidden() and ro_page.locator("#retry").is_hidden(), "the read-only token gets no cancel or retry button")
        ro.close()

        # Phone-sized screenshots of every page.
        phone = self.context(browser, PHONE, token=args.submit_token, is_mobile=True, has_touch=True)
        phone_page = phone.new_page()
        self.watch(phone_page)
        for name, path in [
            ("campaigns", "/ui/"),
            ("campaign-done", f"/ui/campaigns/{quick_id}"),
            ("campaign-failed", f"/ui/campaigns/{failing}"),
            ("variation", f"/ui/campaigns/{quick_id}/variations/0"),
            ("sample", f"/ui/campaigns/{quick_id}/sample"),
            ("submit", "/ui/submit"),
        ]:
            phone_page.goto(self.url + path)
            self.ready(phone_page)
            if phone_page.locator(".figures img").count():
                self.load_figures(phone_page)
            width = phone_page.evaluate("document.documentElement.scrollWidth")
            self.check(width <= PHONE["width"], f"{name} fits a {PHONE['width']} px phone without sideways scrolling of the page ({width} px)")
            self.shot(phone_page, f"{name}-phone")
        phone.close()

        # Every page's weight on a first load: bytes and requests until it is drawn.
        for name, path in [
            ("campaigns", "/ui/"),
            ("campaign (done)", f"/ui/campaigns/{quick_id}"),
            ("variation", f"/ui/campaigns/{quick_id}/variations/0"),
            ("sample week", f"/ui/campaigns/{quick_id}/sample"),
            ("submit", "/ui/submit"),
        ]:
            self.weigh(browser, name, path)

        self.check(not self.page_errors, f"no script error on any page {self.page_errors}")
        ctx.close()

    def completion_latency(self, page, campaign_id):
        """Per finished job: when the page first showed a done count that includes it, less when
        the coordinator accepted the worker's completion (done_ms). Jobs finished before the
        page was first drawn are left out."""
        seen = page.evaluate("window.__doneSeen")
        jobs = self.api(f"/v1/campaigns/{campaign_id}/jobs?state=done&limit=1000")["jobs"]
        done_ms = sorted(j["done_ms"] for j in jobs)
        shown = [(int(text), ms) for text, ms, _ in seen if text.isdigit()]
        filling = []
        for text, _, known in seen:
            if text.isdigit() and (not filling or filling[-1][1] != known):
                filling.append((int(text), known))
        print(
            "MEASURED summary rows known by jobs done: "
            + ", ".join(f"{done} jobs: {known} rows" for done, known in filling),
            flush=True,
        )
        if not shown:
            raise Failed("the page never showed a done count")
        first_drawn = shown[0][1]
        latencies = []
        for k, completed in enumerate(done_ms, start=1):
            if completed < first_drawn:
                continue
            when = next((ms for count, ms in shown if count >= k), None)
            if when is None:
                raise Failed(f"the page never showed job {k} of {len(done_ms)} done")
            latencies.append(when - completed)
        self.check(len(latencies) > 0, f"the page showed each of {len(latencies)} completions")
        line = (
            f"MEASURED completion-to-page latency over {len(latencies)} jobs: "
            f"median {statistics.median(latencies):.0f} ms, min {min(latencies):.0f} ms, "
            f"max {max(latencies):.0f} ms"
        )
        print(line, flush=True)
        self.latency = line

    def weigh(self, browser, name, path):
        ctx = self.context(browser, DESKTOP, token=self.args.submit_token)
        page = ctx.new_page()
        requests = []
        finished = []
        page.on("request", lambda r: requests.append(r))
        page.on("requestfinished", lambda r: finished.append(r))
        page.goto(self.url + path)
        self.ready(page)
        page.wait_for_timeout(1500)
        total = 0
        static_n = api_n = 0
        static_b = api_b = 0
        for r in finished:
            sizes = r.sizes()
            size = sizes["responseBodySize"] + sizes["responseHeadersSize"]
            total += size
            if "/ui/" in r.url:
                static_n += 1
                static_b += size
            else:
                api_n += 1
                api_b += size
        pending = len(requests) - len(finished)
        line = (
            f"MEASURED page weight {name}: {len(requests)} requests, {total} bytes "
            f"({static_n} page and assets, {static_b} B; {api_n} API, {api_b} B; "
            f"{pending} open long poll)"
        )
        print(line, flush=True)
        self.weights.append(line)
        ctx.close()


def fmt(value, digits):
    """A number as Intl.NumberFormat('en-US') writes it with `digits` decimals (round half
    away from zero on the exact value, grouping commas); None (JSON null) as an em dash."""
    if value is None:
        return "—"
    quantum = Decimal(1).scaleb(-digits)
    d = Decimal(value).quantize(quantum, rounding=ROUND_HALF_UP)
    return f"{d:,.{digits}f}"


def formatted(cell, stat, pick, digits):
    s = cell[stat]
    if pick == "range":
        lo, hi = fmt(s["min"], digits), fmt(s["max"], digits)
        return "—" if lo == hi == "—" else f"{lo} – {hi}"
    return fmt(s[pick], digits)


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--url", required=True)
    parser.add_argument("--submit-token", required=True)
    parser.add_argument("--read-token", required=True)
    parser.add_argument("--campaign", required=True)
    parser.add_argument("--out", required=True)
    parser.add_argument("--chromium", default=os.environ.get("CHROMIUM", "/usr/bin/chromium"))
    run = Run(parser.parse_args())
    try:
        run.run()
    except Exception as e:  # a failed check, or Playwright's timeout waiting for one
        print(f"FAILED: {type(e).__name__}: {e}", flush=True)
        print(f"dashboard: {len(run.passed)} checks held before the failure", flush=True)
        return 1
    print(f"dashboard: all {len(run.passed)} checks held", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
