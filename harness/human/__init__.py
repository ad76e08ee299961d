"""Human teaching: a person gives the corrective feedback, in a window or a browser, and every session replays.

Above the run core (harness/loop.py, config, tracking) and the synthetic teachers (harness/teachers/), which
never import it. One job a module:

- keymap.py: which key gives which h, per env (pure data; the window's pygame names and the browser's
  ``event.code``);
- controls.py: the key state of a session (held keys, pause, speed, stop), without pygame;
- window.py: the pygame window (drawing, the display, its key events);
- teacher.py: HumanTeacher, the Teacher protocol on a person's keys, shown on any display (the window, a browser);
- session.py: the session file (session.json), one format for window and browser sessions;
- playback.py: ReplayTeacher, a recorded session's feedback given back;
- teach.py: a session's phases (the paper's protocol), running them, recording, replaying (``ppmp teach``);
- feedback_stats.py + calibration.py: feedback statistics of any teacher and the teacher-model fits;
- protocol.py: a browser study's protocol file (participants, conditions, order, counterbalancing, consent);
- roster.py: the study's participants on disk (pseudonyms, hashed link tokens, consent, progress);
- channel.py: one participant's browser display (frames out, key events in) between the server and the worker;
- server.py: the study's ASGI app (``ppmp serve-teach``): pages, websockets, one worker thread a participant;
- page.html: the participant's page (consent, the frame, the panel, the keys; its script sends the key events).
"""
