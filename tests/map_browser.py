"""The fleet map in a real headless Chromium (Debian's, through its chromedriver), during a
`laei demo --kill-uav 3`: five UAV markers that move, the leader's term, a wrong token refused
in the page, the killed UAV's failed marker and the recovery goals, HOLD from the page confirmed by
the API, and a screenshot.

    python tests/map_browser.py URL TOKEN OUT_DIR

Exits 0 when every check passes; prints what it saw. Driven by tests/fleet_map.rs.
"""

import json
import os
import sys
import time
import urllib.request

from selenium import webdriver
from selenium.webdriver.chrome.service import Service
from selenium.webdriver.common.by import By


def wait(what, within, f):
    end = time.time() + within
    while True:
        try:
            v = f()
            if v:
                return v
        except Exception:  # the page is redrawing: try again
            pass
        if time.time() > end:
            raise SystemExit(f"FAIL: {what} within {within} s")
        time.sleep(0.2)


def api(base, path, token, body=None):
    req = urllib.request.Request(base + path, method="POST" if body is not None else "GET")
    req.add_header("Authorization", "Bearer " + token)
    if body is not None:
        req.add_header("Content-Type", "application/json")
        req.data = json.dumps(body).encode()
    with urllib.request.urlopen(req, timeout=5) as r:
        return json.loads(r.read())


def main():
    url, token, out = sys.argv[1], sys.argv[2], sys.argv[3]
    base = url.split("/?")[0].rstrip("/")
    o = webdriver.ChromeOptions()
    o.binary_location = os.environ.get("LAEI_CHROMIUM", "/usr/bin/chromium")
    for a in ["--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
              "--window-size=1280,900"]:
        o.add_argument(a)
    d = webdriver.Chrome(service=Service(os.environ.get("LAEI_CHROMEDRIVER", "/usr/bin/chromedriver")),
                         options=o)
    try:
        d.get(url)
        el = lambda css: d.find_element(By.CSS_SELECTOR, css)
        tok = el("#token")

        # No token, then a wrong one: refused, and the page says so.
        wait("a refusal without the token", 15, lambda: "refused" in el("#conn").get_attribute("class"))
        tok.clear()
        tok.send_keys("not-the-token")
        d.execute_script("arguments[0].dispatchEvent(new Event('change'))", tok)
        wait("a refusal of the wrong token", 15,
             lambda: "wrong or missing token" in el("#answer").text
             and "refused" in el("#conn").get_attribute("class"))
        print("wrong token:", el("#answer").text)

        # The right token: live.
        tok.clear()
        tok.send_keys(token)
        d.execute_script("arguments[0].dispatchEvent(new Event('change'))", tok)
        wait("the stream with the token", 15, lambda: "ok" in el("#conn").get_attribute("class"))
        wait("five UAV markers", 30, lambda: len(d.find_elements(By.CSS_SELECTOR, "#uavs g.uav")) == 5)
        pos = lambda: {g.get_attribute("id"): (g.get_attribute("data-x"), g.get_attribute("data-y"))
                       for g in d.find_elements(By.CSS_SELECTOR, "#uavs g.uav")}
        first = pos()
        wait("markers that move", 30, lambda: sum(pos()[k] != v for k, v in first.items()) >= 4)
        term = wait("the leader's term", 10, lambda: el("#term").text.strip())
        print("term:", term, "leader:", el("#leader").text)
        if term != "1":
            raise SystemExit(f"FAIL: term {term!r}, expected 1")

        # UAV 3 killed at 14 s: a failed marker, and recovery goals off the fleet file's.
        wait("UAV 3's failed marker", 60,
             lambda: el("#uav-3").get_attribute("data-state") == "failed")

        def moved_goals():
            n = 0
            for i in (1, 2, 4, 5):
                g, h = el(f"#goal-{i}"), el(f"#home-goal-{i}")
                gx, gy = float(g.get_attribute("data-x")), float(g.get_attribute("data-y"))
                hx, hy = float(h.get_attribute("data-x")), float(h.get_attribute("data-y"))
                n += abs(gx - hx) + abs(gy - hy) > 1e-3
            return n >= 1
        wait("the recovery in the event list", 15,
             lambda: any("recovery after 3 failed" in li.text
                         for li in d.find_elements(By.CSS_SELECTOR, "#events li")))
        wait("goals off the fleet file's (the dashed ones)", 15, moved_goals)
        print("UAV 3 failed; recovery goals shown")
        d.save_screenshot(os.path.join(out, "map-after-kill.png"))

        # HOLD from the page: every UAV in the air holds, the API says so.
        el("#act-all").click()
        el("#act-hold").click()
        wait("the page's answer to hold", 10, lambda: "ok" in el("#answer").get_attribute("class"))

        def holding():
            s = api(base, "/status", token)
            live = [u for u in s["uavs"] if not u["failed"]]
            return live and all(u["mode"] == "holding" for u in live)
        wait("the swarm holding (API)", 10, holding)
        print("hold:", el("#answer").text)
        shot = os.path.join(out, "map.png")
        d.save_screenshot(shot)
        # Resume, so the demo can finish its mission.
        api(base, "/command", token, {"command": "start"})
        size = os.path.getsize(shot)
        if size < 20_000:
            raise SystemExit(f"FAIL: the screenshot is {size} bytes: blank?")
        print(f"screenshot {shot} ({size} bytes)")
    finally:
        d.quit()


if __name__ == "__main__":
    main()
