// The events WebSocket (/api/events): JSON messages {type, time, data}. Reconnects by itself
// with exponential backoff; onStatus(live, retryInSeconds) says whether what it shows is live.
// A server with an API token closes a socket without it with code 4401: the page asks for the
// token and reconnects at once.
import { requestToken, token, withToken } from "./auth.js";

const UNAUTHORIZED = 4401;

export function connectEvents({ onMessage, onStatus, path = "/api/events" }) {
  const scheme = location.protocol === "https:" ? "wss" : "ws";
  let delay = 0.5;
  let socket = null;
  let timer = null;
  let closed = false;

  function open() {
    timer = null;
    const sent = token();
    socket = new WebSocket(`${scheme}://${location.host}${withToken(path)}`);
    socket.addEventListener("open", () => {
      delay = 0.5;
      onStatus(true, null);
    });
    socket.addEventListener("message", (event) => {
      let message;
      try { message = JSON.parse(event.data); } catch { return; }
      onMessage(message);
    });
    socket.addEventListener("close", async (event) => {
      if (closed) return;
      onStatus(false, delay);
      if (event.code === UNAUTHORIZED && await requestToken(sent, event.reason)) {
        open();
        return;
      }
      timer = setTimeout(open, delay * 1000);
      delay = Math.min(delay * 2, 5);
    });
    // An error is always followed by close, which schedules the retry.
  }

  open();
  return {
    close() {
      closed = true;
      if (timer) clearTimeout(timer);
      socket?.close();
    },
  };
}
