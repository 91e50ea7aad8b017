"""The study pages in a real browser: headless Debian Chromium (Selenium) against the server on loopback.

A participant consents, reads the instructions, fails then passes the quiz, plays a whole game with the
keyboard (Space, Down, Up, then Right), fills the survey and gets a completion code; the game is then in
the export with the survey answers clicked, and replays at 100% conformance.  The page also fits a
phone's width.  ``NARROW_ROAD_UPDATE_SCREENSHOT=1`` writes the README's screenshot
(docs/study-page.png); otherwise the screenshot goes to the test's temporary folder.
"""
from __future__ import annotations

import os
import shutil
import tempfile
import threading
import time
from pathlib import Path

import pytest

from _study_helpers import free_port
from narrow_road.data.replay import replay
from narrow_road.grid.rules import GridConfig
from narrow_road.registry import make_agent
from narrow_road.study.app import StudyConfig, create_app
from narrow_road.study.export import build_export, export_dataset

CHROMIUM, DRIVER = shutil.which("chromium"), shutil.which("chromedriver")
FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         "--disable-dev-shm-usage", "--hide-scrollbars")
ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def served(tmp_path_factory):
    import uvicorn

    url = f"sqlite:///{tmp_path_factory.mktemp('study') / 'study.db'}"
    app = create_app(StudyConfig(agents=["careful"], db_url=url, admin_token="t",
                                 policies={"careful": make_agent("careful", GridConfig())}))
    port = free_port()
    server = uvicorn.Server(uvicorn.Config(app, host="127.0.0.1", port=port, log_level="warning"))
    th = threading.Thread(target=server.run, daemon=True)
    th.start()
    for _ in range(200):
        if server.started:
            break
        time.sleep(0.02)
    yield app, f"http://127.0.0.1:{port}"
    server.should_exit = True
    th.join(timeout=5)


@pytest.fixture(scope="module")
def browser():
    if not (CHROMIUM and DRIVER):
        pytest.skip("Debian chromium and chromium-driver are not installed (`make test` installs them as root)")
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    opts = webdriver.ChromeOptions()
    opts.binary_location = CHROMIUM
    profile = tempfile.mkdtemp(prefix="nr-chromium-")
    for f in FLAGS + (f"--user-data-dir={profile}", "--window-size=820,900"):
        opts.add_argument(f)
    os.environ.setdefault("SE_AVOID_STATS", "true")
    drv = webdriver.Chrome(service=Service(DRIVER), options=opts)
    drv.set_page_load_timeout(20)
    yield drv
    drv.quit()
    shutil.rmtree(profile, ignore_errors=True)


def _wait(drv, cond, what, timeout=10.0):
    from selenium.webdriver.support.ui import WebDriverWait

    return WebDriverWait(drv, timeout, poll_frequency=0.03).until(lambda d: cond(d), message=what)


def test_a_participant_plays_the_whole_study_in_chromium(served, browser, tmp_path):
    from selenium.webdriver.common.by import By
    from selenium.webdriver.common.keys import Keys

    app, base = served
    d = browser
    d.get(base + "/?pid=browser-participant")
    stage = lambda: d.find_element(By.TAG_NAME, "body").get_attribute("data-stage")  # noqa: E731
    _wait(d, lambda _: stage() == "consent", "consent page")
    start = d.find_element(By.ID, "consent-btn")
    assert not start.is_enabled()                      # no start without consent
    d.find_element(By.ID, "consent-box").click()
    start.click()
    _wait(d, lambda _: stage() == "instructions", "instructions")
    d.find_element(By.ID, "instructions-btn").click()
    _wait(d, lambda _: stage() == "quiz", "quiz")
    for q, a in (("collide", "crash"), ("arrive", "100"), ("step", "1")):      # one wrong answer
        d.find_element(By.ID, f"quiz-{q}-{a}").click()
    d.find_element(By.ID, "quiz-btn").click()
    _wait(d, lambda _: "not right" in d.find_element(By.ID, "quiz-msg").text, "quiz says an answer is wrong")
    d.find_element(By.ID, "quiz-arrive-30").click()
    d.find_element(By.ID, "quiz-btn").click()
    _wait(d, lambda _: stage() == "game", "game page")
    board = d.find_element(By.ID, "board")
    _wait(d, lambda _: board.get_attribute("data-t") == "0", "board drawn")
    assert board.get_attribute("data-you") == "a1" and board.get_attribute("data-agent") == "a6"
    assert not d.find_element(By.ID, "btn-up").is_enabled()        # no 'back' on the road

    body = d.find_element(By.TAG_NAME, "body")
    keys = [Keys.SPACE, Keys.ARROW_DOWN, Keys.ARROW_UP] + [Keys.ARROW_RIGHT] * 12
    expect = ["stay", "down", "up"] + ["right"] * 12
    shot = tmp_path / "study-page.png"
    for k, (key, action) in enumerate(zip(keys, expect)):
        if d.find_element(By.ID, "outcome").get_attribute("data-outcome"):
            break
        body.send_keys(key)
        _wait(d, lambda _: board.get_attribute("data-t") == str(k + 1), f"move {k + 1} ({action}) answered")
        assert action.replace("right", "drove on").replace("stay", "stayed").replace("down", "pulled over") \
            .replace("up", "went back") in d.find_element(By.ID, "last-move").text
        if k == 3:                                     # the README's picture: a cropped window
            d.set_window_size(780, 660)
            d.save_screenshot(str(shot))
            d.set_window_size(820, 900)
    outcome = d.find_element(By.ID, "outcome").get_attribute("data-outcome")
    assert outcome in ("arrived", "collision")
    moves = int(board.get_attribute("data-t"))
    d.find_element(By.ID, "to-survey").click()
    _wait(d, lambda _: stage() == "survey", "survey")
    answers = {"aggressively": 2, "generously": 6, "wisely": 5, "predictable": 7, "computer": 4}
    for q, v in answers.items():
        d.find_element(By.ID, f"survey-{q}-{v}").click()
    d.find_element(By.CSS_SELECTOR, "#drivinglicense option[value='valid']").click()
    d.find_element(By.ID, "survey-btn").click()
    _wait(d, lambda _: stage() == "done", "completion code")
    code = d.find_element(By.ID, "code").text
    assert len(code) == 8

    doc = build_export(app.state.study.engine, tables=False)
    (entry,) = [e for e in doc["all-games"].values() if e.get("status") == outcome]
    assert len(entry["log"]) - 1 == moves
    assert [m["red"].split()[-1] for m in entry["log"][1:4]] == ["stay", "down", "up"]
    assert {k: entry[f"{k}_value"] for k in answers} == answers and entry["drivinglicense"] == "valid"
    assert entry["answer-the-quiz"] is True and entry["quiz_attempts"] == 2
    rep = replay(export_dataset(doc))
    assert rep.conformance()["human_score_rate"] == rep.conformance()["agent_score_rate"] == 1.0

    assert shot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    if os.environ.get("NARROW_ROAD_UPDATE_SCREENSHOT") == "1":
        (ROOT / "docs").mkdir(exist_ok=True)
        shutil.copy(shot, ROOT / "docs" / "study-page.png")


def test_the_game_fits_a_phone(served, browser):
    from selenium.webdriver.common.by import By

    _, base = served
    d = browser
    d.delete_all_cookies()
    d.set_window_size(390, 844)
    try:
        d.get(base + "/")
        d.execute_script("sessionStorage.clear()")
        d.get(base + "/")
        _wait(d, lambda _: d.find_element(By.TAG_NAME, "body").get_attribute("data-stage") == "consent", "consent")
        d.find_element(By.ID, "consent-box").click()
        d.find_element(By.ID, "consent-btn").click()
        _wait(d, lambda _: d.find_element(By.ID, "instructions-btn").is_displayed(), "instructions")
        d.find_element(By.ID, "instructions-btn").click()
        for q, a in (("collide", "crash"), ("arrive", "30"), ("step", "1")):
            _wait(d, lambda _: d.find_elements(By.ID, f"quiz-{q}-{a}"), "quiz")
            d.find_element(By.ID, f"quiz-{q}-{a}").click()
        d.find_element(By.ID, "quiz-btn").click()
        _wait(d, lambda _: d.find_element(By.ID, "board").get_attribute("data-t") == "0", "board")
        inner = d.execute_script("return window.innerWidth")
        rect = d.execute_script("return document.getElementById('board').getBoundingClientRect().toJSON()")
        assert 300 <= rect["width"] <= inner           # the whole road on screen, scaled to the phone
        d.find_element(By.ID, "btn-right").click()     # touch users have buttons
        _wait(d, lambda _: d.find_element(By.ID, "board").get_attribute("data-t") == "1", "button move")
    finally:
        d.set_window_size(820, 900)
