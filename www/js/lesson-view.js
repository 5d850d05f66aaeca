// The Lessons tab: the list of lessons (lessons.js reads them) and the
// lesson on screen, with the button that loads its experiment.

import { el } from "./form.js";
import { lessonList, loadLesson, markdown } from "./lessons.js";
import { changed } from "./panels.js";
import { runNow } from "./runs.js";
import { openDock, showTab } from "./tabs.js";
import { $, app, status } from "./state.js";
import { tools } from "./engine.js";

/** Lists the lessons. */
export async function setupLessons() {
  const list = $("#lesson-list");
  try {
    const lessons = await lessonList();
    list.replaceChildren(...lessons.map((l) => el("li", {}, el("button", { type: "button", class: "link", text: l.title, onclick: () => openLesson(l) }))));
  } catch (e) {
    list.replaceChildren(el("li", { text: e.message }));
  }
}

/**
 * Opens a lesson in the column beside the views: its text stays on screen
 * while its experiment runs on the time plots. Loading the experiment shows
 * the plots and leaves the focus on the button (the task goes on from there).
 */
async function openLesson(l) {
  const box = $("#lesson");
  try {
    const { experiment, body } = await loadLesson(l.file);
    box.innerHTML = markdown(body);
    $("#h-dock").textContent = l.title;
    if (experiment) {
      const json = (await tools()).toJson(experiment);
      const load = async (ev) => {
        const button = ev.currentTarget;
        app.exp = JSON.parse(json);
        changed({ rerender: true });
        showTab("plots");
        button.focus();
        await runNow();
        status(`Loaded and ran the experiment of "${l.title}": its text stays beside the plots`);
      };
      box.prepend(el("div", { class: "row" }, el("button", { type: "button", class: "primary", text: "Load this lesson's experiment and run it", onclick: load })));
    }
    if (openDock()) status("The lesson opened beside the plots; the experiment's panels folded to make room (▸ Panels opens them)");
    box.focus({ preventScroll: true });
  } catch (e) {
    openDock();
    box.replaceChildren(el("p", { class: "error", text: `${l.file}: ${e.message}` }));
  }
}
