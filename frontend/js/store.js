// What the page's modules share: the open demonstration and its selected step, the live
// connection; and a small publish / subscribe between them (topics: "demo" when the open
// demonstration changes or reloads, "selection" when another step is selected, "socket" when
// the events WebSocket connects or drops, "token" when the operator gives an API token, and
// each event type of /api/events).

export const store = {
  demo: null, // the open demonstration, with its steps
  selectedStepId: null,
  socketLive: false,
  reachable: true, // the server answered the last request
  replayActive: false, // a replay the page follows is running (the robot is the replay's)
  activeTraining: () => null, // stepId -> its training run still going, if any (training.js)
};

const listeners = new Map();

export function on(topic, listener) {
  if (!listeners.has(topic)) listeners.set(topic, []);
  listeners.get(topic).push(listener);
}

export function emit(topic, data) {
  for (const listener of listeners.get(topic) ?? []) listener(data);
}

export function selectedStep() {
  return store.demo?.steps.find((step) => step.id === store.selectedStepId) ?? null;
}

export const stepName = (step) => `step ${step.position + 1} (${step.action})`;
