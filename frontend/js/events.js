// The events WebSocket (/api/events): JSON messages {type, time, data}. Reconnects by itself
// with exponential backoff; onStatus(live, retryInSeconds) says whether what it shows is live.

export function connectEvents({ onMessage, onStatus, url }) {
  const address = url ?? `${location.protocol === "https:" ? "wss" : "ws"}://${location.host}/api/events`;
  let delay = 0.5;
  let socket = null;
  let timer = null;
  let closed = false;

  function open() {
    timer = null;
    socket = new WebSocket(address);
    socket.addEventListener("open", () => {
      delay = 0.5;
      onStatus(true, null);
    });
    socket.addEventListener("message", (event) => {
      let message;
      try { message = JSON.parse(event.data); } catch { return; }
      onMessage(message);
    });
    socket.addEventListener("close", () => {
      if (closed) return;
      onStatus(false, delay);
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
