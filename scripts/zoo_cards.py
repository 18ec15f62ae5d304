"""Make every shipped zoo card (model_cards/*/README.md) again with the current card generator
(:func:`retinakit.zoo.registry.refresh_card`): from each checkpoint, keeping each card's
"Evaluation" and "Replay" sections. The checkpoints (weights) are not touched.

    PYTHONPATH=$PWD .venv/bin/python scripts/zoo_cards.py
"""

from retinakit.zoo.registry import list_models, refresh_card

if __name__ == "__main__":
    for entry in list_models():
        print(refresh_card(entry.name))
