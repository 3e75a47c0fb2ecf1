"""``animesh kiosk``: an unattended installation where children animate creatures with their
bodies. See docs/kiosk.md and app/kiosk/kiosk.py."""
