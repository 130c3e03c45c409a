"""``python -m lerobot_handshadow.convert.sample OUT.bag``: the built-in sample recording and its truth."""

from lerobot_handshadow.convert.sample.builtin import main

main()
