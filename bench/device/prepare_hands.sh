# Sourced after prepare_objects.sh by the device benches of onboarded hands (issue 20): unpacks
# the MuJoCo Menagerie hands (.devdata/hands.tar.xz, made here from ../shared/data/hands) into
# /tmp/data/hands and the hands onboarded here (.devdata/onboard.tar.xz: DIR/<hand>/ as
# `python -m mjx_graspadmm.hand init ... --out DIR/<hand> --name <hand> --capsules` wrote it;
# init is minutes of CPU per hand) into /tmp/onboard. The onboarded files name the Menagerie
# models by the paths they had here: relative ones (the spec's validation_mjcf, ../../work/...)
# and absolute ones (the fitted MJCF's meshdir) both become /tmp/data/hands/...
# Made here with:
#   (cd ../shared/data && tar cJf "$OLDPWD/.devdata/hands.tar.xz" hands)
#   (cd DIR/.. && tar cJf "$OLDPWD/.devdata/onboard.tar.xz" "$(basename DIR)")  # DIR = .../onboard
mkdir -p /tmp/data && tar xJf .devdata/hands.tar.xz -C /tmp/data || return 1
rm -rf /tmp/onboard && tar xJf .devdata/onboard.tar.xz -C /tmp || return 1
find /tmp/onboard \( -name '*.yaml' -o -name '*.xml' \) -exec sed -i \
  -e 's#\(\.\./\)\+work/shared/data/hands#/tmp/data/hands#g' \
  -e 's#/work/shared/data/hands#/tmp/data/hands#g' {} + || return 1
ls /tmp/onboard
