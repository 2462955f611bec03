# Test-only dataset (tests/helpers/toy_data.py); used with hydra.searchpath=[file://tests/helpers/conf].
_target_: tests.helpers.toy_data.ToyFacadeDataset
root: ""
split: train
n: 6
height: 256
width: 256
window_width: 30.0
