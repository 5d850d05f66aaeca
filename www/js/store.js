// The browser's own storage: the experiment on the panels (localStorage, a
// small JSON text) and the runs kept for comparison (IndexedDB: their
// display copies are typed arrays, which localStorage cannot hold), so a
// reload finds the lab as it was left. Every failure (private mode, a full
// disk, storage turned off) leaves the lab working without it.

const EXP_KEY = "piezolab.experiment";
const DB = "piezolab";
const STORE = "kept";

/** Saves the experiment's JSON text. */
export function saveExperiment(json) {
  try {
    localStorage.setItem(EXP_KEY, json);
  } catch {
    // storage full or off: the lab goes on without it
  }
}

/** The saved experiment's JSON text, or null. */
export function loadExperiment() {
  try {
    return localStorage.getItem(EXP_KEY);
  } catch {
    return null;
  }
}

/** Forgets the saved experiment. */
export function forgetExperiment() {
  try {
    localStorage.removeItem(EXP_KEY);
  } catch {
    // nothing saved
  }
}

function open() {
  return new Promise((resolve, reject) => {
    if (typeof indexedDB === "undefined") return reject(new Error("no IndexedDB"));
    const req = indexedDB.open(DB, 1);
    req.onupgradeneeded = () => req.result.createObjectStore(STORE);
    req.onsuccess = () => resolve(req.result);
    req.onerror = () => reject(req.error);
  });
}

async function tx(mode, f) {
  const db = await open();
  try {
    return await new Promise((resolve, reject) => {
      const t = db.transaction(STORE, mode);
      const req = f(t.objectStore(STORE));
      t.oncomplete = () => resolve(req?.result);
      t.onerror = () => reject(t.error);
      t.onabort = () => reject(t.error);
    });
  } finally {
    db.close();
  }
}

/** Saves the kept runs (plain objects with typed arrays). Resolves false if the browser refused. */
export async function saveKept(runs) {
  try {
    await tx("readwrite", (s) => s.put(runs, "runs"));
    return true;
  } catch {
    return false;
  }
}

/** The saved kept runs, or []. */
export async function loadKept() {
  try {
    return (await tx("readonly", (s) => s.get("runs"))) ?? [];
  } catch {
    return [];
  }
}
