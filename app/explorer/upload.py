"""The scene-file input of the page, which checks a file's size in the browser before sending it.

Panel's ``FileInput`` sends any file, base64-encoded, in one websocket message. A file above the
message limit closed the tab's connection, and a large one that fitted still cost the server its
decoding and parsing. :class:`SceneUpload` reads the file in the browser and sends its text only
if it has at most ``max_bytes``; otherwise, and for an empty file, it sends the reason instead
(``refused``). Each upload or refusal bumps ``count``, so the same file chosen twice is seen
twice: the page watches ``count``.
"""
from __future__ import annotations

import param
from panel.custom import JSComponent

from .hosting import MAX_UPLOAD_BYTES

__all__ = ["SceneUpload"]


class SceneUpload(JSComponent):
    """A file input for a scene JSON; ``text`` / ``filename`` / ``refused`` / ``count``."""

    text = param.String(default="", doc="The last accepted file's text")
    filename = param.String(default="", doc="The last file's name")
    refused = param.String(default="", doc="Why the last file was not sent ('' if it was)")
    count = param.Integer(default=0, doc="Files chosen so far (accepted or refused)")
    max_bytes = param.Integer(default=MAX_UPLOAD_BYTES, constant=True,
                              doc="Largest file sent to the server")

    _esm = """
export function render({ model }) {
  const input = document.createElement('input');
  input.type = 'file';
  input.accept = '.json,application/json';
  input.setAttribute('aria-label', 'Load a scene (JSON)');
  input.addEventListener('change', () => {
    const file = input.files[0];
    if (!file) return;
    const done = (fields) => {
      for (const [k, v] of Object.entries(fields)) model[k] = v;
      model.count = model.count + 1;
      input.value = '';
    };
    if (file.size > model.max_bytes) {
      const mb = (x) => parseFloat((x / 1e6).toPrecision(3));
      done({filename: file.name, text: '', refused: `${file.name} has ${mb(file.size)} MB; a `
            + `scene file may have at most ${mb(model.max_bytes)} MB on this server`});
    } else if (file.size === 0) {
      done({filename: file.name, text: '', refused: `${file.name} is empty`});
    } else {
      file.text().then(
        (text) => done({filename: file.name, refused: '', text: text}),
        (err) => done({filename: file.name, text: '', refused: `${file.name} could not be `
                       + `read: ${err}`}));
    }
  });
  return input;
}
"""
