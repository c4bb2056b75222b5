// One path for every command the dashboard sends: the protocol's client message (goal, pose,
// velocity, resume, stop, cancel, an alert seen), over the websocket while it is open, else as
// the body of its REST route (the same schema: `REST_ROUTES` of the generated protocol.js).
// A refusal comes back as the websocket's `error` frame (a toast) or as the REST answer.

import { api, errorText, toast } from "./api.js";
import { REST_ROUTES } from "./protocol.js";

/** @typedef {import("./protocol.js").ClientMessage} ClientMessage */
/** @typedef {(message: ClientMessage, refused?: (reason: string) => void) => void} Command */

/**
 * The command sender of a websocket link.
 * @param {{send: (message: ClientMessage) => boolean}} link sends a message, false when offline
 * @returns {Command} `refused(reason)` hears a REST refusal (default: a toast)
 */
export function commandSender(link) {
  return (message, refused = (reason) => toast(`${message.type}: ${reason}`, true)) => {
    if (link.send(message)) return;
    const route = REST_ROUTES[message.type];
    if (!route) return;
    const [method, path] = route.split(" ");
    api(method, path, method === "DELETE" ? undefined : message).catch((err) => refused(errorText(err)));
  };
}
