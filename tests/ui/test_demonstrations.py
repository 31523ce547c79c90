"""Demonstrations on the page: duplicate, export (a download of the archive) and import (an
uploaded file; a bad one is refused with the server's message), in a real browser."""

from __future__ import annotations

from playwright.sync_api import expect


def steps_of(lab, demo_id: int) -> list[tuple]:
    demo = lab.ok(lab.api.get(f"/api/demonstrations/{demo_id}"))
    return [(s["action"], tuple(round(v, 4) for v in s["ee_position"])) for s in demo["steps"]]


def test_duplicate_export_and_import_round_trip(page, lab, tmp_path, screenshots):
    lab.reset()
    lab.create_with_keyboard(page, "round trip")
    steps = page.locator("#steps li.step")
    page.keyboard.press("m")
    expect(steps).to_have_count(1)
    lab.ok(lab.api.post("/api/robot/jog", json={"dz": 0.05}))
    page.keyboard.press("m")
    expect(steps).to_have_count(2)
    original_id = int(page.locator("#demos li.open").get_attribute("data-id"))

    page.locator("#demos li.open button", has_text="Duplicate").click()
    expect(page.locator("#open-demo-name")).to_contain_text("round trip (copy)")
    copy_id = int(page.locator("#demos li.open").get_attribute("data-id"))
    assert copy_id != original_id
    expect(steps).to_have_count(2)
    assert steps_of(lab, copy_id) == steps_of(lab, original_id)
    page.screenshot(path=screenshots / "10-duplicated.png")

    with page.expect_download() as download_info:
        page.locator("#demos li.open button", has_text="Export").click()
    download = download_info.value
    assert download.suggested_filename == "round trip (copy).cobot.zip"  # the server's name for it
    archive = tmp_path / download.suggested_filename
    download.save_as(archive)
    assert archive.read_bytes()[:2] == b"PK"
    expect(page.locator("#messages")).to_contain_text("Exported")

    page.set_input_files("#import-file", str(archive))
    expect(page.locator("#messages")).to_contain_text("Imported “round trip (copy)” (2 steps)")
    # the import opens the new demonstration (same name as the copy): wait for the list to show it
    imported_id = lab.wait_until(
        lambda: (i := int(page.locator("#demos li.open").get_attribute("data-id"))) not in (
            original_id, copy_id) and i,
        what="the imported demonstration opened")
    assert steps_of(lab, imported_id) == steps_of(lab, original_id)
    expect(page.locator("#steps li.step img.thumb")).to_have_count(2)
    lab.wait_until(lambda: page.evaluate(
        "() => [...document.querySelectorAll('#steps img.thumb')]"
        ".every(i => i.complete && i.naturalWidth > 0)"),
        what="the imported thumbnails")
    expect(page.locator("#demos li")).to_have_count(
        lab.ok(lab.api.get("/api/demonstrations?limit=200"))["total"])
    page.screenshot(path=screenshots / "11-imported.png")


def test_importing_a_file_that_is_no_archive_shows_the_servers_message(page, lab, tmp_path):
    before = lab.ok(lab.api.get("/api/demonstrations?limit=200"))["total"]
    bogus = tmp_path / "not-an-archive.zip"
    bogus.write_bytes(b"this is not a zip file")
    page.set_input_files("#import-file", str(bogus))
    message = page.locator("#messages .message.error").first
    expect(message).to_contain_text("Could not import not-an-archive.zip")
    expect(message).to_contain_text("not a ZIP archive")
    assert lab.ok(lab.api.get("/api/demonstrations?limit=200"))["total"] == before
