/* Resolvers on the motor shafts: the absolute motor angle (resolver plus
 * rotation count) rounded to the nearest of `counts` steps per revolution. */
#include <math.h>

#include "arm.h"

double resolver_quantize(double angle, double counts) {
    const double step = 6.283185307179586 / counts;  /* 2 pi / counts */
    return step * floor(angle / step + 0.5);
}
