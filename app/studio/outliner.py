"""Two of the studio's panels (drawn as tabs beside Source and Edit by app.studio.panels):

- the Outliner: the character's parts as a tree of joints (each shape a root), its takes;
  a click selects (the viewport tints the part), hide/show leaves a part out of the viewport
  (a view setting, not an edit), a take's hide/show mutes it; the field above the tree renames
  the selected joint (the part, when it is the part's root), the one under the takes the
  selected take (Enter or Rename: one edit, undone by Ctrl+Z);
- the History: every edit of the project with its label, the undone ones greyed; a click
  undoes or redoes to just after that edit.
"""
from __future__ import annotations

from imgui_bundle import imgui

from animesh.app.studio.view import children_lists

GREY = (0.55, 0.55, 0.58, 1.0)


def _tree(app, sk, kids, j: int, hidden_above: bool, reveal: set) -> None:
    st, ui = app.studio, app.ui
    name = sk.names[j]
    hidden = name in st.hidden
    if ui.small_button("show" if hidden else "hide", f"outliner_vis_{name}", visible_only=True):
        st.set_hidden(name, not hidden)
    imgui.same_line()
    flags = imgui.TreeNodeFlags_.open_on_arrow | imgui.TreeNodeFlags_.span_avail_width
    if not kids[j]:
        flags |= imgui.TreeNodeFlags_.leaf
    if sk.parent[j] < 0:
        flags |= imgui.TreeNodeFlags_.default_open
    if name == st.selected_joint:
        flags |= imgui.TreeNodeFlags_.selected
    greyed = hidden or hidden_above
    if greyed:
        imgui.push_style_color(imgui.Col_.text, GREY)
    if j in reveal:
        imgui.set_next_item_open(True)  # the joint selected elsewhere lies below: open the way to it
    is_open = imgui.tree_node_ex(f"{name}###node_{name}", flags)
    if name == st.selected_joint and app.outliner_shown != name:
        app.outliner_shown = name
        imgui.set_scroll_here_y(0.5)
    ui.note(f"outliner_{name}", visible_only=True)
    if greyed:
        imgui.pop_style_color()
    if imgui.is_item_clicked() and not imgui.is_item_toggled_open():
        st.selected_joint = name
        st.message, st.message_ok = f"selected {name} ({len(st.part_of(name))} joints)", True
    if is_open:
        for k in kids[j]:
            _tree(app, sk, kids, k, greyed, reveal)
        imgui.tree_pop()


def rename_field(app, wid: str, current: str, rename, width: float | None = None) -> None:
    """A field holding ``current``'s name (``width`` pixels, default: the row less the button):
    Enter or its Rename button calls ``rename(current, typed)``. It is filled again whenever
    ``current`` changes."""
    ui = app.ui
    if app.rename_for.get(wid) != current:
        app.rename_for[wid] = current
        app.rename_text[wid] = current
    imgui.set_next_item_width(width if width is not None else max(imgui.get_content_region_avail().x - 70, 60))
    # A click selects the whole name, so what is typed replaces it.
    entered, app.rename_text[wid] = imgui.input_text(
        f"##{wid}", app.rename_text[wid],
        imgui.InputTextFlags_.enter_returns_true | imgui.InputTextFlags_.auto_select_all)
    ui.note(wid)
    imgui.same_line()
    if (ui.button("Rename", wid + "_go") or entered) and app.rename_text[wid] != current:
        rename(current, app.rename_text[wid])


def outliner_body(app) -> None:
    st, ui = app.studio, app.ui
    ch = st.character
    if ch is None:
        imgui.text("no character")
        return
    sk = ch.skeleton
    kids = children_lists(sk.parent)
    roots = list(sk.roots())
    imgui.text(f"{len(roots)} shape(s), {sk.joint_count} joints")
    if st.selected_joint in sk.names:
        rename_field(app, "rename_joint", st.selected_joint, st.rename_joint)
    takes_h = min(30.0 + 24.0 * len(ch.takes), 130.0) + (28.0 if st.selected_take else 0.0)
    if imgui.begin_child("##outliner_tree", (0, max(imgui.get_content_region_avail().y - takes_h, 60))):
        reveal = set()
        if st.selected_joint in sk.names and app.outliner_shown != st.selected_joint:
            a = int(sk.parent[sk.index(st.selected_joint)])
            while a >= 0:
                reveal.add(a)
                a = int(sk.parent[a])
        for r in roots:
            _tree(app, sk, kids, int(r), False, reveal)
    imgui.end_child()
    imgui.separator_text(f"takes ({len(ch.takes)})")
    if st.selected_take in {t.name for t in ch.takes}:
        rename_field(app, "rename_take", st.selected_take, st.rename_take)
    for k, t in enumerate(ch.takes):
        if ui.small_button("show" if t.muted else "hide", f"outliner_take_vis_{k}", visible_only=True):
            st.mute(t.name)
        imgui.same_line()
        if t.muted:
            imgui.push_style_color(imgui.Col_.text, GREY)
        clicked, _ = imgui.selectable(f"{t.name}  ({t.part}, {t.duration:.2f} s)###take_{k}", st.selected_take == t.name)
        ui.note(f"outliner_take_{k}", visible_only=True)
        if t.muted:
            imgui.pop_style_color()
        if clicked:
            st.selected_take = t.name


def history_body(app) -> None:
    st, ui = app.studio, app.ui
    items = st.history()
    log = st.session.log
    cursor = log.cursor if log is not None else 0
    if ui.button("Undo (Ctrl+Z)", "history_undo"):
        st.undo()
    imgui.same_line()
    if ui.button("Redo (Ctrl+Shift+Z)", "history_redo"):
        st.redo()
    imgui.text(f"{len(items)} edit(s), {cursor} done" if items else "no edits yet")
    if imgui.begin_child("##history", (0, 0)):
        for i, (label, done) in enumerate(items):
            if not done:
                imgui.push_style_color(imgui.Col_.text, GREY)
            clicked, _ = imgui.selectable(f"{i + 1}. {label}###hist{i}", i == cursor - 1)
            ui.note(f"history_{i}", visible_only=True)
            if not done:
                imgui.pop_style_color()
            if clicked:
                st.jump_to(i + 1)
        if app.history_seen != len(items):  # a new edit: show it
            app.history_seen = len(items)
            imgui.set_scroll_here_y(1.0)
    imgui.end_child()
