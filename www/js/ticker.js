// A steady tick for the stage client's heartbeat (bridge.js): a worker's
// timers keep their pace when the tab is in the background, the page's do
// not. Message a period in ms to start ticking, 0 to stop.
let timer = null;
onmessage = (ev) => {
  clearInterval(timer);
  timer = ev.data > 0 ? setInterval(() => postMessage(0), ev.data) : null;
};
