"""The studio: the paper's whole workflow in one window.

``animesh studio`` opens one pyglet window with our renderer in a viewport and Dear ImGui
panels around it (source, matching, takes and timeline, editing, files). Every action a person
takes there — a button, a key, a click or a drag in the viewport — becomes one session command
(:meth:`animesh.app.session.core.Session.execute`), so the studio writes the same session log
as ``animesh session`` and a studio session replays headless to the same project.

Modules: :mod:`.view` (the orbit camera, picking bones and chains on screen), :mod:`.controller`
(the :class:`~.controller.Studio`: the session, what each action sends, undo groups, autosave;
no GUI) with its :mod:`.match_actions` (source, matching, dwell, pedal) and :mod:`.take_actions`
(count-in, takes, timeline); :mod:`.panels` and :mod:`.dialogs` (Dear ImGui), :mod:`.keys` (every
key), :mod:`.interact` (the viewport's clicks and drags, the keys), :mod:`.window` (the window,
the frame loop), :mod:`.status` (the status file tests read), :mod:`.files` (the file dialog's
folder listing).
"""
