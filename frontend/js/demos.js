// The demonstrations: list, create, open, rename, duplicate, export (the archive as a download),
// import (an archive file, uploaded) and delete.
import { register } from "./actions.js";
import { del, get, getBlob, patch, post, request } from "./api.js";
import { $, el, plural } from "./dom.js";
import { attempt, say } from "./messages.js";
import { closeDemo, openDemo } from "./steps.js";
import { on, store } from "./store.js";

let demos = [];

async function loadDemos() {
  const page = await attempt("Could not list the demonstrations", () => get("/api/demonstrations?limit=200"));
  if (!page) return;
  demos = page.items;
  renderDemos();
}

function renderDemos() {
  const list = $("#demos");
  list.replaceChildren(...demos.map(demoItem));
  if (!demos.length) list.append(el("li", { className: "muted", textContent: "None yet: create one above." }));
}

function demoItem(demo) {
  const isOpen = store.demo?.id === demo.id;
  const open = el("button", { className: "link", textContent: demo.name, title: "Open", type: "button" });
  open.addEventListener("click", () => openDemo(demo.id));
  const item = el("li", { className: isOpen ? "open" : "", dataset: { id: demo.id } },
    el("div", { className: "demo-head" }, open, el("span", { className: "muted", textContent: plural(demo.step_count, "step") })));
  if (isOpen) {
    item.append(el("div", { className: "demo-buttons" },
      demoButton("Rename", "Rename this demonstration", () => renameDemo(demo)),
      demoButton("Duplicate", "Make a copy with the same steps and examples", () => duplicateDemo(demo)),
      demoButton("Export", "Download this demonstration as an archive (.cobot.zip)", () => exportDemo(demo)),
      demoButton("Delete", "Delete this demonstration", () => deleteDemo(demo), "small danger")));
  }
  return item;
}

function demoButton(text, title, onClick, className = "small secondary") {
  const button = el("button", { className, textContent: text, title, type: "button" });
  button.addEventListener("click", onClick);
  return button;
}

// The open demonstration's step count follows its edits.
function syncOpenDemo(demo) {
  const summary = demos.find((d) => d.id === demo?.id);
  if (summary) summary.step_count = demo.steps.length;
  renderDemos();
}

async function createDemo(name) {
  const demo = await attempt("Could not create the demonstration", () => post("/api/demonstrations", { name }));
  if (!demo) return;
  say(`Created “${demo.name}”.`);
  await loadDemos();
  await openDemo(demo.id);
}

async function renameDemo(demo) {
  const name = prompt("New name", demo.name);
  if (!name || name === demo.name) return;
  const done = await attempt("Could not rename", () => patch(`/api/demonstrations/${demo.id}`, { name }));
  if (!done) return;
  await loadDemos();
  if (store.demo?.id === demo.id) await openDemo(demo.id);
}

async function duplicateDemo(demo) {
  const copy = await attempt(`Could not duplicate “${demo.name}”`, () => post(`/api/demonstrations/${demo.id}/duplicate`));
  if (!copy) return;
  say(`Duplicated “${demo.name}” as “${copy.name}”.`);
  await loadDemos();
  await openDemo(copy.id);
}

async function exportDemo(demo) {
  const file = await attempt(`Could not export “${demo.name}”`, () => getBlob(`/api/demonstrations/${demo.id}/export`));
  if (!file) return;
  const link = el("a", { href: URL.createObjectURL(file.blob), download: fileName(file.headers, demo) });
  document.body.append(link);
  link.click();
  link.remove();
  setTimeout(() => URL.revokeObjectURL(link.href), 60_000);
  say(`Exported “${demo.name}” as ${link.download}.`);
}

// The name the server gives the archive (Content-Disposition), else one made from the demo's.
function fileName(headers, demo) {
  const disposition = headers.get("content-disposition") ?? "";
  const utf8 = /filename\*=UTF-8''([^;]+)/i.exec(disposition);
  if (utf8) return decodeURIComponent(utf8[1]);
  const plain = /filename="([^"]+)"/i.exec(disposition);
  return plain ? plain[1] : `demonstration-${demo.id}.cobot.zip`;
}

async function importDemo(file) {
  const imported = await attempt(`Could not import ${file.name}`, () =>
    request("POST", "/api/demonstrations/import", { body: file, contentType: "application/zip" }));
  if (!imported) return;
  say(`Imported “${imported.name}” (${plural(imported.step_count, "step")}).`);
  await loadDemos();
  await openDemo(imported.id);
}

async function deleteDemo(demo) {
  if (!confirm(`Delete “${demo.name}” and its ${plural(demo.step_count, "step")}?`)) return;
  const done = await attempt("Could not delete", () => del(`/api/demonstrations/${demo.id}`));
  if (done === undefined) return;
  closeDemo(demo.id);
  say(`Deleted “${demo.name}”.`);
  await loadDemos();
}

export function installDemos() {
  register({ "new-demo": () => $("#new-demo-name").focus() });
  $("#new-demo").addEventListener("submit", (event) => {
    event.preventDefault();
    const input = $("#new-demo-name");
    const name = input.value.trim();
    if (!name) return;
    input.value = "";
    input.blur(); // back to the shortcuts
    createDemo(name);
  });
  const picker = $("#import-file");
  $("#import-button").addEventListener("click", () => picker.click());
  picker.addEventListener("change", () => {
    const [file] = picker.files;
    picker.value = ""; // the same file again is a new choice
    if (file) importDemo(file);
  });
  on("demo", syncOpenDemo);
  on("token", loadDemos);
  loadDemos();
}
